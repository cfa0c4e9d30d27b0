"""Lazy, cached loading of the pipeline's trained checkpoints for closed-loop evaluation.

Layout (the paths dvc.yaml's training stages write, under ``root``)::

    generator/<task>/checkpoint.pt        FlowGenerator      (stage train_generator@<task>)
    cond_generator/<task>/checkpoint.pt   CondFlowGenerator  (stage train_cond_generator@<task>)
    flowbot3d/<task>/checkpoint.pt        FlowBot3D          (stage train_flowbot3d@<task>)
    verifier/<task>/<variant>/model.pt    verifier variant   (stage train_verifier@<task>)

Every model is read once (``weights_only=True``), moved to ``device`` and kept in eval mode;
one :class:`ModelStore` is shared by all the policies of a worker so that e.g. the generator is
loaded once for generator_only, HAVE, the oracles and every ablation.

``overrides`` replace a default path (``have rollout --checkpoint``): keys ``"generator"``,
``"cond_generator"``, ``"flowbot3d"``, ``"verifier"`` (any variant) or ``"verifier:<variant>"``
(that variant only; wins over ``"verifier"``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import torch

from have.io import CheckpointError, read_torch
from have.models.registry import MODELS, load_model

__all__ = ["ModelStore", "resolve_device"]


def _stage(kind: str, task: str) -> str:
    """The stage that writes ``kind``'s checkpoints of ``task`` (dvc.yaml)."""
    return f"train_{kind}@{task}"


def resolve_device(device: str | torch.device) -> torch.device:
    """``"auto"``: CUDA when available, else CPU; ``"cpu"`` / ``"cuda"`` (/ ``"cuda:1"``) as given."""
    if isinstance(device, torch.device):
        return device
    if device == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} requested but CUDA is not available")
    return torch.device(device)


class ModelStore:
    """Checkpoints of one task, loaded on first use and cached (see the module doc)."""

    def __init__(self, root: str | Path = "models", task: str = "fullset",
                 overrides: Mapping[str, str | Path] | None = None, device: str | torch.device = "cpu"):
        self.root = Path(root)
        self.task = str(task)
        self.overrides = {str(k): Path(v) for k, v in (overrides or {}).items()}
        bad = [k for k in self.overrides
               if k not in (*MODELS, "verifier") and not k.startswith("verifier:")]
        if bad:
            raise ValueError(f"unknown checkpoint override keys {bad}; valid: "
                             f"{', '.join(MODELS)}, verifier, verifier:<variant>")
        self.device = resolve_device(device)
        self._cache: dict[str, Any] = {}

    # -- paths --------------------------------------------------------------------------------

    def path(self, kind: str, variant: str = "have") -> Path:
        """The checkpoint file of ``kind`` ("generator" | "cond_generator" | "flowbot3d" | "verifier")."""
        if kind == "verifier":
            key = f"verifier:{variant}"
            if key in self.overrides:
                return self.overrides[key]
            if "verifier" in self.overrides:
                return self.overrides["verifier"]
            return self.root / "verifier" / self.task / variant / "model.pt"
        if kind not in MODELS:
            raise ValueError(f"unknown model kind {kind!r}; valid: {', '.join(MODELS)}, verifier")
        return self.overrides.get(kind, self.root / kind / self.task / MODELS[kind].checkpoint)

    def _require(self, kind: str, variant: str = "have") -> Path:
        p = self.path(kind, variant)
        if not p.is_file():
            made_by = _stage(kind, self.task)
            overridden = p in self.overrides.values()
            how = "given as a checkpoint override" if overridden else f"run `dvc repro {made_by}`"
            raise FileNotFoundError(f"{kind} checkpoint not found: {p} ({how}; stage {made_by} makes it)")
        return p

    # -- models -------------------------------------------------------------------------------

    def _generator_kind(self, kind: str):
        if kind not in self._cache:
            path = self._require(kind)
            self._cache[kind] = self._loaded(kind, path, lambda: load_model(kind, path, map_location="cpu"))
        return self._cache[kind]

    def _loaded(self, kind: str, path: Path, load):
        """load() in eval mode on the store's device; a file of another kind or architecture (a
        mismatched state dict, a missing key) is one :class:`CheckpointError` naming it and its stage."""
        try:
            return load().to(self.device).eval()
        except CheckpointError:
            raise
        except (ValueError, KeyError, RuntimeError) as e:
            first = next((ln.strip() for ln in str(e).splitlines() if ln.strip()), "")[:160]
            raise CheckpointError(f"{path}: not a usable {kind} checkpoint ({type(e).__name__}: {first}); "
                                  f"stage {_stage(kind, self.task)} writes one") from e

    def generator(self):
        """The unconditional FlowGenerator (HAVE's proposals, generator_only, the oracles)."""
        return self._generator_kind("generator")

    def cond_generator(self):
        """The history-conditioned CondFlowGenerator (cond_diffusion, FlowBotHD, have_cond)."""
        return self._generator_kind("cond_generator")

    def flowbot3d(self):
        """The FlowBot3D regressor."""
        return self._generator_kind("flowbot3d")

    def _verifier_state(self, variant: str) -> dict:
        key = f"verifier_state:{variant}"
        if key not in self._cache:
            path = self._require("verifier", variant)
            state = read_torch(path)
            if not isinstance(state, dict) or "config" not in state:
                raise ValueError(f"{path}: not a verifier checkpoint (have.models.verifier.save_verifier)")
            self._cache[key] = {"path": path, "extra": dict(state.get("extra") or {})}
        return self._cache[key]

    def verifier(self, variant: str = "have"):
        """The verifier variant's best model (``model.pt``), in eval mode on ``device``."""
        key = f"verifier:{variant}"
        if key not in self._cache:
            from have.models.verifier import load_verifier

            path = self._verifier_state(variant)["path"]
            self._cache[key] = self._loaded("verifier", path, lambda: load_verifier(path, map_location=self.device))
        return self._cache[key]

    def verifier_inputs(self, variant: str = "have") -> dict:
        """What the verifier was trained on, from model.pt's ``extra``: {"points": cloud size
        (0 = all points of the observation), "max_history": most recent steps kept (0 = all)}.
        Checkpoints written before these were recorded give 0 / 0."""
        extra = self._verifier_state(variant)["extra"]
        return {"points": int(extra.get("points", 0) or 0), "max_history": int(extra.get("max_history", 0) or 0)}
