"""Regenerate tabletop_pose_a.json and tabletop_pose_b.json (run from the repository root)."""
import json, numpy as np
from scipy.spatial.transform import Rotation
rng = np.random.default_rng(7)
world = {
    "table1": ("Table", [0.00, 0.00, 0.70]),
    "book1": ("Book", [0.25, 0.10, 0.75]),
    "cup1": ("Cup", [-0.22, 0.18, 0.76]),
    "remote1": ("Remote", [0.05, -0.25, 0.735]),
    "shelf1": ("Shelf", [1.30, 0.10, 1.00]),
    "book2": ("Book", [1.30, 0.15, 1.05]),
    "box1": ("Box", [0.10, -0.90, 0.20]),
    "chair1": ("Chair", [-0.80, -0.50, 0.45]),
}
classes = ["Book", "Box", "Chair", "Cup", "Remote", "Shelf", "Table"]
def post(label, conf):
    p = np.full(len(classes), (1 - conf) / (len(classes) - 1)); p[classes.index(label)] = conf; return p
poses = {
    "a": (Rotation.from_euler("z", 35, degrees=True), np.array([-1.5, -1.0, 0.0]), ["table1","book1","cup1","remote1","box1","chair1"]),
    "b": (Rotation.from_euler("z", -120, degrees=True), np.array([2.0, 1.5, 0.0]), ["table1","book1","cup1","remote1","shelf1","book2","box1"]),
}
for name, (R, t, seen) in poses.items():
    objs = []
    for oid in seen:
        label, p = world[oid]
        q = R.inv().apply(np.array(p) - t) + rng.normal(0, 0.004, 3)
        pr = post(label, 0.85)
        lab = label
        if name == "b" and oid == "book1":
            # Seen edge-on from pose B: the detector calls the book a box, without much confidence.
            pr = np.full(len(classes), 0.03); pr[classes.index("Box")] = 0.45; pr[classes.index("Book")] = 0.40
            lab = "Box"
        pr = pr / pr.sum()
        objs.append({"id": f"{name}_{oid}", "label": lab, "position": [round(v, 4) for v in q], "posterior": [round(v, 4) for v in pr]})
    # make posteriors sum to 1 after rounding
    for o in objs:
        s = sum(o["posterior"]); k = int(np.argmax(o["posterior"])); o["posterior"][k] = round(o["posterior"][k] + 1 - s, 6)
    doc = {"schema": "onnverify.semantic_map/1", "name": f"tabletop_pose_{name}", "classes": classes, "objects": objs}
    json.dump(doc, open(f"examples/maps/tabletop_pose_{name}.json", "w"), indent=1)
