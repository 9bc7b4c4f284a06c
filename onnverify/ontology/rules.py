"""Horn rules over the scene ontology (eq:ont_rule_1, eq:ont_rule_2) and their file format.

Rule file format (``*.rules``, UTF-8), one rule per line::

    # comment (to the end of the line)
    cup_graspable [eq:ont_rule_1]: Cup(?x) -> Graspable(?x)
    book_on_table [eq:ont_rule_2]: Table(?x), On(?y, ?x), Book(?y) -> CandidateForPickUp(?y)

``name [source]: body -> head``. ``name`` is unique in the file (letters, digits, ``_ - .``);
``[source]`` is optional free text (where the rule comes from). Body and head are
comma-separated atoms ``P(t)`` (a class: ``t rdf:type onn:P``) or ``P(t, u)`` (a relation:
``t onn:P u``). A term is a variable ``?x`` or a node id constant (``table1``). Every head
variable must occur in the body (the rule is range-restricted, so forward chaining stays
inside the scene's nodes and terminates). A malformed line raises ``RuleSyntaxError`` whose
``details`` hold ``line``, ``column`` and ``path``.

Each rule compiles to a SPARQL CONSTRUCT query (:meth:`Rule.to_sparql`) over the vocabulary
of :mod:`onnverify.ontology.namespace`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from onnverify.errors import OntologyError, RuleSyntaxError
from onnverify.ontology.namespace import EDGE, NODE, ONN, node_iri

__all__ = ["PAPER_RULES", "Atom", "Rule", "load_rules", "parse_rules"]

_IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
_NAME_RE = re.compile(r"\s*([A-Za-z_][A-Za-z0-9_.\-]*)\s*")
_SOURCE_RE = re.compile(r"\[([^\]]*)\]\s*")
_ATOM_RE = re.compile(rf"\s*({_IDENT})\s*\(")
_TERM_RE = re.compile(rf"\s*(\?{_IDENT}|[A-Za-z0-9_][A-Za-z0-9_.\-]*)\s*")


@dataclass(frozen=True)
class Atom:
    """``predicate(terms...)``: a class atom (one term) or a relation atom (two terms)."""

    predicate: str
    terms: tuple[str, ...]

    @property
    def is_class(self) -> bool:
        """True for a unary (class) atom."""
        return len(self.terms) == 1

    def variables(self) -> tuple[str, ...]:
        """The variables (``?x``) among the terms, in order."""
        return tuple(t for t in self.terms if t.startswith("?"))

    def __str__(self) -> str:
        return f"{self.predicate}({', '.join(self.terms)})"

    def sparql(self) -> str:
        """The triple pattern of this atom."""
        terms = [t if t.startswith("?") else f"<{node_iri(t)}>" for t in self.terms]
        if self.is_class:
            return f"{terms[0]} a onn:{self.predicate} ."
        return f"{terms[0]} onn:{self.predicate} {terms[1]} ."


@dataclass(frozen=True)
class Rule:
    """A Horn rule ``body -> head`` (eq:ont_rule_1 and eq:ont_rule_2 are two).

    Attributes:
        name: unique name; source: where it comes from (``"eq:ont_rule_1"``, free text).
        body, head: conjunctions of atoms.
        line, path: where it was read (0 and ``""`` for rules built in code).
    """

    name: str
    body: tuple[Atom, ...]
    head: tuple[Atom, ...]
    source: str = ""
    line: int = 0
    path: str = ""

    def __post_init__(self) -> None:
        # Rules built in code get the checks the parser makes on rule files.
        body, head = tuple(self.body), tuple(self.head)
        if not body or not head:
            raise OntologyError(f"rule {self.name!r}: expected a non-empty body and head", field="rule")
        for atom in body + head:
            if not isinstance(atom, Atom) or len(atom.terms) not in (1, 2) or not re.fullmatch(_IDENT, atom.predicate):
                raise OntologyError(
                    f"rule {self.name!r}: expected atoms P(t) or P(t, u) with P an identifier, got {atom!r}", field="rule"
                )
        body_vars = {v for a in body for v in a.variables()}
        missing = sorted({v for a in head for v in a.variables()} - body_vars)
        if missing:
            raise OntologyError(f"rule {self.name!r}: head variables {missing} do not occur in the body", field="rule")
        object.__setattr__(self, "body", body)
        object.__setattr__(self, "head", head)

    def classes(self) -> set[str]:
        """Class names used in the body."""
        return {a.predicate for a in self.body if a.is_class}

    def relations(self) -> set[str]:
        """Relation names used in the body."""
        return {a.predicate for a in self.body if not a.is_class}

    def derives(self) -> set[str]:
        """Predicates the head can add."""
        return {a.predicate for a in self.head}

    def variables(self) -> tuple[str, ...]:
        """Body variables in order of first appearance."""
        seen: dict[str, None] = {}
        for atom in self.body:
            for v in atom.variables():
                seen.setdefault(v, None)
        return tuple(seen)

    def __str__(self) -> str:
        src = f" [{self.source}]" if self.source else ""
        return f"{self.name}{src}: {', '.join(map(str, self.body))} -> {', '.join(map(str, self.head))}"

    def to_sparql(self) -> str:
        """The SPARQL CONSTRUCT query this rule compiles to."""
        head = " ".join(a.sparql() for a in self.head)
        body = " ".join(a.sparql() for a in self.body)
        return (
            f"PREFIX onn: <{ONN}>\nPREFIX node: <{NODE}>\nPREFIX edge: <{EDGE}>\n"
            f"CONSTRUCT {{ {head} }}\nWHERE {{ {body} }}"
        )

    def to_sparql_select(self) -> str:
        """The same WHERE clause as a SELECT of the body variables (the bindings explain each fact);
        an ASK query for a rule without variables."""
        body = " ".join(a.sparql() for a in self.body)
        if not self.variables():  # a ground rule: does its body hold?
            return f"PREFIX onn: <{ONN}>\nASK {{ {body} }}"
        return f"PREFIX onn: <{ONN}>\nSELECT DISTINCT {' '.join(self.variables())}\nWHERE {{ {body} }}"


class _Line:
    def __init__(self, text: str, lineno: int, path: str) -> None:
        self.text, self.lineno, self.path, self.pos = text, lineno, path, 0

    def fail(self, reason: str) -> RuleSyntaxError:
        col = self.pos + 1
        return RuleSyntaxError(
            f"{self.path}:{self.lineno}:{col}: {reason}\n    {self.text.rstrip()}\n    {' ' * self.pos}^",
            field=f"line {self.lineno}",
            line=self.lineno,
            column=col,
            path=self.path,
        )

    def skip(self) -> None:
        while self.pos < len(self.text) and self.text[self.pos].isspace():
            self.pos += 1

    def expect(self, token: str, what: str) -> None:
        self.skip()
        if not self.text.startswith(token, self.pos):
            found = self.text[self.pos : self.pos + 10] or "end of line"
            raise self.fail(f"expected {what}, found {found!r}")
        self.pos += len(token)

    def match(self, regex: re.Pattern) -> re.Match | None:
        m = regex.match(self.text, self.pos)
        if m:
            self.pos = m.end()
        return m


def _atoms(line: _Line, stop: str | None) -> tuple[Atom, ...]:
    atoms = []
    while True:
        line.skip()
        start = line.pos
        m = line.match(_ATOM_RE)
        if not m:
            found = line.text[line.pos : line.pos + 10] or "end of line"
            raise line.fail(f"expected an atom like Cup(?x) or On(?y, ?x), found {found!r}")
        terms = []
        while True:
            t = line.match(_TERM_RE)
            if not t:
                raise line.fail("expected a variable ?x or a node id")
            terms.append(t.group(1))
            line.skip()
            if line.text.startswith(",", line.pos):
                line.pos += 1
                continue
            line.expect(")", "',' or ')' after a term")
            break
        if len(terms) > 2:
            line.pos = start
            raise line.fail(f"{m.group(1)} has {len(terms)} arguments; atoms take 1 (class) or 2 (relation)")
        atoms.append(Atom(m.group(1), tuple(terms)))
        line.skip()
        if line.text.startswith(",", line.pos):
            line.pos += 1
            continue
        if stop is None:
            if line.pos < len(line.text):
                raise line.fail(f"unexpected {line.text[line.pos:line.pos + 10]!r} after the head")
            return tuple(atoms)
        if line.text.startswith(stop, line.pos):
            line.pos += len(stop)
            return tuple(atoms)
        found = line.text[line.pos : line.pos + 10] or "end of line"
        raise line.fail(f"expected ',' or {stop!r}, found {found!r}")


def parse_rules(text: str, *, path: str = "<rules>") -> tuple[Rule, ...]:
    """Parse ``text`` in the rule file format of the module docstring; raises ``RuleSyntaxError``.

    ``path`` names the source in messages and in each rule's ``path``.
    """
    rules: list[Rule] = []
    names: dict[str, int] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        code = raw.split("#", 1)[0]
        if not code.strip():
            continue
        line = _Line(code, lineno, path)
        m = line.match(_NAME_RE)
        if not m:
            raise line.fail("expected a rule name (letters, digits, _ - .) at the start of the line")
        name = m.group(1)
        source_m = line.match(_SOURCE_RE)
        line.expect(":", "':' after the rule name (name [source]: body -> head)")
        body = _atoms(line, "->")
        head = _atoms(line, None)
        if name in names:
            line.pos = 0
            raise line.fail(f"rule name {name!r} already used on line {names[name]}")
        names[name] = lineno
        body_vars = {v for a in body for v in a.variables()}
        for atom in head:
            for v in atom.variables():
                if v not in body_vars:
                    line.pos = code.index("->")
                    raise line.fail(f"head variable {v} of rule {name!r} does not occur in the body")
        rules.append(Rule(name, body, head, source_m.group(1).strip() if source_m else "", lineno, path))
    return tuple(rules)


def load_rules(path: str | Path) -> tuple[Rule, ...]:
    """Read and parse the rule file at ``path``; raises ``RuleSyntaxError`` (file unreadable: ``line`` 0)."""
    p = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise RuleSyntaxError(f"{p}: cannot read rule file ({err})", line=0, column=0, path=p) from err
    return parse_rules(text, path=p)


def _paper_rules() -> tuple[Rule, ...]:
    ref = resources.files("onnverify").joinpath("data/rules/paper_rules.rules")
    return parse_rules(ref.read_text(encoding="utf-8"), path="onnverify/data/rules/paper_rules.rules")


#: eq:ont_rule_1 (Cup(x) -> Graspable(x)) and eq:ont_rule_2 (Table(x), On(y, x), Book(y) ->
#: CandidateForPickUp(y)), read from ``onnverify/data/rules/paper_rules.rules``.
PAPER_RULES: tuple[Rule, ...] = _paper_rules()
