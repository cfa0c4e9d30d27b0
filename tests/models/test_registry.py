"""The model registry: every kind builds from its config, loads from the checkpoint its stage writes,
and is the one list the training stage and the model store offer."""

import pytest

from have.eval.model_store import ModelStore
from have.models.configs import GeneratorConfig
from have.models.registry import MODELS, build_model, load_model
from have.train.generator_stage import MODELS as STAGE_MODELS


def test_every_kind_loads_from_the_path_its_stage_writes(tiny_models):
    store = ModelStore(tiny_models, "fullset")
    for name, kind in MODELS.items():
        path = store.path(name)
        assert path == tiny_models / name / "fullset" / kind.checkpoint
        model = load_model(name, path)
        assert isinstance(model, kind.build) and not model.training
        assert type(model) is type(build_model(name, model.cfg))  # the same class from its config
        assert type(getattr(store, name)()) is type(model)  # what the policies get from the store


def test_kinds_are_one_list():
    assert STAGE_MODELS is MODELS
    with pytest.raises(ValueError, match="unknown model kind 'nope'.*flowbot3d, verifier"):
        build_model("nope", GeneratorConfig())
    with pytest.raises(TypeError, match="flowbot3d is built from a FlowBot3DConfig, got GeneratorConfig"):
        build_model("flowbot3d", GeneratorConfig())
    with pytest.raises(ValueError, match="unknown checkpoint override keys"):
        ModelStore("models", overrides={"genrator": "x.pt"})
