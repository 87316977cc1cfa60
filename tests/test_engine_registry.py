"""The engine registry lists the engines from their descriptors (engines/*.toml)."""

from pathlib import Path

import pytest

import granbench.engines as registry
from granbench.engines import ENGINES, engine_names, get_engine
from granbench.errors import InputError
from granbench.resources import descriptors_dir


def test_every_descriptor_is_an_engine_with_its_adapter():
    names = {p.stem for p in descriptors_dir().glob("*.toml")}
    assert set(ENGINES) == names and len(ENGINES) == len(names)
    for name in ENGINES:
        engine = get_engine(name)
        assert engine.name == name and engine.descriptor.name == name


def test_order_is_declared_then_by_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    for name, order in (("zeta", "order = 1\n"), ("alpha", "order = 2\n"), ("mid", ""),
                        ("beta", "")):
        (tmp_path / f"{name}.toml").write_text(f'name = "{name}"\n{order}')
    monkeypatch.setattr(registry, "descriptors_dir", lambda: tmp_path)
    assert engine_names() == ("zeta", "alpha", "beta", "mid")


def test_unknown_engine_is_one_input_error_listing_the_engines():
    with pytest.raises(InputError) as exc:
        get_engine("abaqus")
    text = str(exc.value)
    assert "--engine" in text and "abaqus" in text and "\n" not in text
    assert all(name in text for name in ENGINES)
