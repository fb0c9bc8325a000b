"""Defaults of the command line that come from the library, not from cli.py."""

import geomtrack.model as model
from geomtrack.cli import build_parser


def test_model_terms_default_is_the_models_own_list(monkeypatch):
    args = build_parser().parse_args(["model", "scene.toml"])
    assert args.terms == ",".join(model.TERMS)
    # a term the model gains is on by default without cli.py being edited
    monkeypatch.setattr(model, "TERMS", model.TERMS + ("adhesion",))
    args = build_parser().parse_args(["model", "scene.toml"])
    assert args.terms.split(",") == list(model.TERMS)
