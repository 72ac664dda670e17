"""The public API (what `binpick.tasks`, `binpick.perception`, `binpick.sim` and `binpick.objects` export)
is documented in one style, Google's: every name and public method has a docstring; a function, a
constructor or a method of two or more parameters says what they are under `Args:` (a dataclass under
`Attributes:`), so the API reference (mkdocstrings) lists them."""

from __future__ import annotations

import dataclasses
import importlib
import inspect

PACKAGES = ("binpick.tasks", "binpick.perception", "binpick.sim", "binpick.objects")


def _parameters(function) -> list[str]:
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):
        return []
    return [p for p in signature.parameters if p not in ("self", "cls")]


def _undocumented() -> list[str]:
    problems = []
    for package in PACKAGES:
        module = importlib.import_module(package)
        for name in module.__all__:
            obj = getattr(module, name)
            doc = inspect.getdoc(obj) or ""
            if not doc:
                problems.append(f"{package}.{name}: no docstring")
                continue
            if inspect.isclass(obj):
                if issubclass(obj, BaseException):
                    continue
                protocol = getattr(obj, "_is_protocol", False)  # typing.Protocol makes its own __init__
                own_init = obj.__dict__.get("__init__")
                init_doc = inspect.getdoc(own_init) if own_init is not None else ""
                if dataclasses.is_dataclass(obj):
                    if "Attributes:" not in doc:
                        problems.append(f"{package}.{name}: a dataclass without Attributes:")
                elif (
                    not protocol
                    and own_init is not None
                    and _parameters(own_init)
                    and "Args:" not in doc + (init_doc or "")
                ):
                    problems.append(f"{package}.{name}: constructor parameters without Args:")
                for attribute, member in obj.__dict__.items():
                    if attribute.startswith("_"):
                        continue
                    function = member.__func__ if isinstance(member, classmethod | staticmethod) else member
                    if isinstance(function, property):
                        function = function.fget
                    if not callable(function):
                        continue
                    if not inspect.getdoc(function):
                        problems.append(f"{package}.{name}.{attribute}: no docstring")
                    elif len(_parameters(function)) >= 2 and "Args:" not in inspect.getdoc(function):
                        problems.append(f"{package}.{name}.{attribute}: parameters without Args:")
            elif callable(obj) and _parameters(obj) and "Args:" not in doc:
                problems.append(f"{package}.{name}: parameters without Args:")
    return problems


def test_the_public_api_is_documented_in_one_style():
    assert _undocumented() == []
