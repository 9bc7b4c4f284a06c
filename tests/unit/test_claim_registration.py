"""Claim registration is explicit (issue 15): the registry imports exactly the modules listed in
``certificates.catalog.CLAIM_MODULES``; every claim class defined in the catalog is registered,
under its own id, once."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

import certificates
import certificates.catalog as catalog
from certificates.registry import Claim, _REGISTRY


def _catalog_modules() -> list[str]:
    return sorted(info.name for info in pkgutil.iter_modules(catalog.__path__))


def _claim_classes() -> list[type[Claim]]:
    """Every concrete Claim subclass that sets an id, defined in a module of the catalog (helper
    modules included; bases that set no id are not claims)."""
    found = []
    for name in _catalog_modules():
        module = importlib.import_module(f"certificates.catalog.{name}")
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if (issubclass(obj, Claim) and obj.__module__ == module.__name__
                    and not inspect.isabstract(obj) and "id" in vars(obj)):
                found.append(obj)
    return found


def test_the_list_names_every_public_catalog_module_once():
    public = [name for name in _catalog_modules() if not name.startswith("_")]
    assert sorted(catalog.CLAIM_MODULES) == public
    assert len(set(catalog.CLAIM_MODULES)) == len(catalog.CLAIM_MODULES)


def test_every_claim_class_of_the_catalog_is_registered_under_its_id():
    certificates.claims()  # loads the registry
    classes = _claim_classes()
    assert classes, "the catalog defines no claim"
    for cls in classes:
        assert cls.id in _REGISTRY, f"{cls.__module__}.{cls.__name__} ({cls.id}) is not registered"
        assert type(_REGISTRY[cls.id]) is cls, f"{cls.id} is registered by {type(_REGISTRY[cls.id])}"


def test_no_id_is_claimed_twice_and_nothing_is_registered_from_outside():
    certificates.claims()
    ids = [cls.id for cls in _claim_classes()]
    assert len(ids) == len(set(ids)), sorted(i for i in ids if ids.count(i) > 1)
    assert sorted(ids) == sorted(c.id for c in certificates.claims())
    assert all(type(c).__module__.startswith("certificates.catalog.") for c in certificates.claims())


def test_each_listed_module_registers_at_least_one_claim():
    registered = [type(c) for c in certificates.claims()]
    for name in catalog.CLAIM_MODULES:
        namespace = vars(importlib.import_module(f"certificates.catalog.{name}"))
        assert any(namespace.get(cls.__name__) is cls for cls in registered), (
            f"certificates.catalog.{name} registers no claim")


def test_a_second_class_under_a_taken_id_is_refused():
    taken = certificates.claims()[0]

    class Impostor(type(taken)):
        pass

    with pytest.raises(ValueError, match="registered twice"):
        certificates.register(Impostor)
    assert type(_REGISTRY[taken.id]) is type(taken)
