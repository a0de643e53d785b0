"""Policies and resume points on disk, loadable without running any code from the files.

A stable-baselines3 ``.zip`` unpickles parts of itself on :meth:`PPO.load` (any
``":serialized:"`` entry of its ``data``), so a shared model file could run arbitrary code.
tethernet therefore saves a policy as two files that load without pickle:

* ``NAME.safetensors``: the policy network's ``state_dict`` (`safetensors`_: a JSON header
  and raw tensor bytes; nothing in it is executed);
* ``NAME.json``: format ``"tethernet-policy/2"``, the architecture (``policy``: net_arch,
  activation, observation and action spaces), the environment settings the policy was
  trained with (``env``: observation scaling, …), the capture model (``capture_config``), the
  step count, and ``weights``: the weights file's name and SHA-256.

:func:`load_policy` rebuilds a stable-baselines3 :class:`ActorCriticPolicy` from the JSON
(only the architectures :func:`policy.train.train` makes: an MLP with a ``Tanh`` or ``ReLU``
activation, a 2-action ``Discrete`` space) and loads the weights into it with
``load_state_dict(strict=True)``.

A training run's resume point is likewise ``resume_<step>.safetensors`` (the policy weights,
the Adam state's tensors and the torch RNG state) with ``resume.json`` (format
``"tethernet-resume/1"``: the optimiser's scalar settings, the legacy NumPy RNG state as JSON,
the step / update / episode counters and the weights file's SHA-256), written weights first,
then the JSON that names them (atomically), so a kill leaves the previous point usable.

Nothing here unpickles: old files (an SB3 ``.zip`` model, ``resume.zip`` with
``resume_rng.pkl``) are refused with :class:`UnsafeFileError`; the stand-alone script
``docs/convert_legacy_model.py`` (outside the package, run by hand on one's own files) turns an
old model into the new form.

A policy file is verified, not trusted: ``weights.sha256`` is required and must match; every
tensor must have the dtype (float32) and shape the architecture in the JSON expects, and no
other tensor may be present; the JSON's fields are checked (types and ranges) before anything
is built from it.  See ``docs/safety.md``.

.. _safetensors: https://huggingface.co/docs/safetensors
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from capture.outputs import file_sha256, write_bytes
from policy.config import PolicyConfigError

if TYPE_CHECKING:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

__all__ = [
    "MODEL_FORMAT",
    "RESUME_FORMAT",
    "UnsafeFileError",
    "build_policy",
    "copy_model",
    "describe_policy",
    "file_sha256",
    "load_policy",
    "load_resume",
    "model_files",
    "read_model_meta",
    "read_resume",
    "save_policy",
    "save_resume",
]

MODEL_FORMAT = "tethernet-policy/2"
RESUME_FORMAT = "tethernet-resume/1"
WEIGHTS_SUFFIX = ".safetensors"
LEGACY_SUFFIX = ".zip"
RESUME_JSON = "resume.json"

#: Activations a policy file may name (the ``torch.nn`` class of that name).
ACTIVATIONS = ("Tanh", "ReLU")


#: A SHA-256 as the metadata writes it.
_SHA256 = re.compile(r"[0-9a-f]{64}")


class UnsafeFileError(PolicyConfigError):
    """A file that can only be loaded by unpickling it (which can run code): always refused."""


def _refuse_pickle(path: Path, what: str) -> UnsafeFileError:
    return UnsafeFileError(
        f"{path} is {what}, which loads only by unpickling and so can run arbitrary code; "
        "tethernet never loads one. Convert your own old model once with "
        "docs/convert_legacy_model.py (docs/safety.md)"
    )


def _write_json(path: Path, data: Any) -> None:
    """Write JSON atomically and never through a link (:func:`capture.outputs.write_bytes`)."""
    write_bytes(path, json.dumps(data, indent=2, allow_nan=False).encode("utf-8"))


def _write_tensors(path: Path, tensors: Mapping[str, Any]) -> None:
    """Write a safetensors file atomically (a temporary file, then a rename), never through
    a link."""
    from safetensors.torch import save

    write_bytes(path, save(dict(tensors)))


#: The largest weights file read (the largest architecture allowed is far smaller).
MAX_WEIGHTS_BYTES = 1 << 30

#: The largest metadata file read (a policy's JSON is a few kB; a resume point's ~30 kB).
MAX_JSON_BYTES = 16 << 20


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-standard JSON constant {name}")


def _read_json(path: Path) -> dict[str, Any]:
    import stat

    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise PolicyConfigError(f"{path} is not a regular file")
        if st.st_size > MAX_JSON_BYTES:
            raise PolicyConfigError(f"{path} is {st.st_size:,} bytes: over {MAX_JSON_BYTES:,}")
        data = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except FileNotFoundError:
        raise PolicyConfigError(f"{path} is missing") from None
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as err:
        raise PolicyConfigError(f"{path} is not readable JSON ({err})") from None
    if not isinstance(data, dict):
        raise PolicyConfigError(f"{path} must hold a JSON object, got {type(data).__name__}")
    return data


# ---------------------------------------------------------------------------- architecture
def describe_policy(policy: ActorCriticPolicy) -> dict[str, Any]:
    """JSON description of a stable-baselines3 actor-critic policy (what
    :func:`build_policy` rebuilds it from)."""
    import gymnasium as gym

    obs, act = policy.observation_space, policy.action_space
    if not isinstance(obs, gym.spaces.Box) or not isinstance(act, gym.spaces.Discrete):
        raise PolicyConfigError(
            f"cannot save a policy of spaces {obs} / {act}: expected a Box observation and a "
            "Discrete action space"
        )
    activation = policy.activation_fn.__name__
    if activation not in ACTIVATIONS:
        raise PolicyConfigError(f"cannot save a policy with activation {activation}")
    arch = policy.net_arch
    return {
        "class": "stable_baselines3.common.policies.ActorCriticPolicy",
        "net_arch": dict(arch) if isinstance(arch, Mapping) else list(arch),
        "activation_fn": activation,
        "share_features_extractor": bool(policy.share_features_extractor),
        "observation_space": {
            "shape": list(obs.shape),
            "low": [_bound_json(x) for x in np.asarray(obs.low, dtype=float)],
            "high": [_bound_json(x) for x in np.asarray(obs.high, dtype=float)],
        },
        "action_space": {"n": int(act.n)},
    }


def _bound_json(x: float) -> float | str:
    """A Box bound as strict JSON: a number, or the string ``"inf"`` / ``"-inf"``."""
    return float(x) if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _layers(where: str, value: Any) -> list[int]:
    if (
        not isinstance(value, list)
        or not 1 <= len(value) <= 16
        or not all(isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 4096 for v in value)
    ):
        raise PolicyConfigError(
            f"{where} = {value!r}: expected a list of 1-16 layer sizes in [1, 4096]"
        )
    return list(value)


def build_policy(desc: Mapping[str, Any], *, where: str = "policy") -> ActorCriticPolicy:
    """A fresh (untrained) :class:`ActorCriticPolicy` of the architecture ``desc``
    (:func:`describe_policy`); every field is checked.

    :raises PolicyConfigError: on a field outside what :func:`policy.train.train` makes.
    """
    import gymnasium as gym
    import torch
    from stable_baselines3.common.policies import ActorCriticPolicy

    if not isinstance(desc, Mapping):
        raise PolicyConfigError(f"{where}: expected a JSON object, got {type(desc).__name__}")
    cls = desc.get("class")
    if cls != "stable_baselines3.common.policies.ActorCriticPolicy":
        raise PolicyConfigError(f"{where}.class = {cls!r}: only ActorCriticPolicy is supported")
    arch = desc.get("net_arch")
    net_arch: list[int] | dict[str, list[int]]
    if isinstance(arch, Mapping):
        if set(arch) != {"pi", "vf"}:
            raise PolicyConfigError(f"{where}.net_arch keys {sorted(arch)}: expected pi and vf")
        net_arch = {k: _layers(f"{where}.net_arch.{k}", arch[k]) for k in ("pi", "vf")}
    else:
        net_arch = _layers(f"{where}.net_arch", arch)
    activation = desc.get("activation_fn")
    if activation not in ACTIVATIONS:
        raise PolicyConfigError(
            f"{where}.activation_fn = {activation!r}: expected one of {list(ACTIVATIONS)}"
        )
    share = desc.get("share_features_extractor", True)
    if not isinstance(share, bool):
        raise PolicyConfigError(f"{where}.share_features_extractor = {share!r}: expected a bool")
    space = desc.get("observation_space")
    if not isinstance(space, Mapping):
        raise PolicyConfigError(f"{where}.observation_space: expected an object")
    shape = space.get("shape")
    if not (
        isinstance(shape, list)
        and len(shape) == 1
        and isinstance(shape[0], int)
        and 1 <= shape[0] <= 4096
    ):
        raise PolicyConfigError(f"{where}.observation_space.shape = {shape!r}: expected [n]")
    bounds = []
    for key in ("low", "high"):
        v = space.get(key)
        if not (
            isinstance(v, list)
            and len(v) == shape[0]
            and all(
                (isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x))
                or x in ("inf", "-inf")
                for x in v
            )
        ):
            raise PolicyConfigError(f"{where}.observation_space.{key}: expected {shape[0]} numbers")
        bounds.append(np.asarray([float(x) for x in v], dtype=np.float32))
    action = desc.get("action_space")
    n_actions = action.get("n") if isinstance(action, Mapping) else None
    if n_actions != 2:
        raise PolicyConfigError(f"{where}.action_space = {action!r}: expected {{'n': 2}}")
    observation_space = gym.spaces.Box(bounds[0], bounds[1], dtype=np.float32)
    return ActorCriticPolicy(
        observation_space,
        gym.spaces.Discrete(2),
        lambda _: 0.0,
        net_arch=net_arch,
        activation_fn=getattr(torch.nn, activation),
        share_features_extractor=share,
    )


# ---------------------------------------------------------------------------- models
def read_model_meta(path: Path) -> dict[str, Any]:
    """The JSON description beside a model (``NAME.json`` for ``NAME.safetensors``); checks
    its format and its ``weights`` entry (the file's name and a SHA-256, both required).

    :raises UnsafeFileError: for a legacy ``.zip`` (never loaded).
    :raises PolicyConfigError: if it is missing, unreadable or of an unknown format.
    """
    if path.suffix == LEGACY_SUFFIX:
        raise _refuse_pickle(path, "a stable-baselines3 .zip model")
    meta_path = path.with_suffix(".json")
    if not meta_path.exists():
        raise PolicyConfigError(
            f"{path}: its metadata {meta_path.name} is missing (a model saved by "
            "tethernet train has one beside it)"
        )
    meta = _read_json(meta_path)
    if meta.get("format") != MODEL_FORMAT:
        raise PolicyConfigError(
            f"{meta_path}: format = {meta.get('format')!r}, expected {MODEL_FORMAT!r}"
        )
    _weights_entry(meta, str(meta_path), path.with_suffix(WEIGHTS_SUFFIX).name)
    return meta


def _weights_entry(meta: Mapping[str, Any], where: str, name: str | None) -> str:
    """The required ``weights`` entry of a policy / resume JSON: ``{"file": name, "sha256":
    64 hex digits}``; returns the SHA-256."""
    weights = meta.get("weights")
    if not isinstance(weights, Mapping) or not isinstance(weights.get("file"), str):
        raise PolicyConfigError(f"{where}: weights.file is required (the weights file's name)")
    if name is not None and weights["file"] != name:
        raise PolicyConfigError(f"{where}: weights.file must name {name}, got {weights['file']!r}")
    sha = weights.get("sha256")
    if not (isinstance(sha, str) and _SHA256.fullmatch(sha)):
        raise PolicyConfigError(
            f"{where}: weights.sha256 = {sha!r}: a SHA-256 of the weights (64 hex digits) is "
            "required; a policy file is verified, never trusted"
        )
    return sha


def save_policy(policy: ActorCriticPolicy, path: str | Path, meta: Mapping[str, Any]) -> Path:
    """Write ``NAME.safetensors`` (weights) and ``NAME.json`` (``meta`` plus the
    architecture and the weights' SHA-256); returns the weights file."""
    weights = Path(path).with_suffix(WEIGHTS_SUFFIX)
    tensors = {k: v.detach().cpu().contiguous() for k, v in policy.state_dict().items()}
    _write_tensors(weights, tensors)
    out = dict(meta)
    out.update(
        format=MODEL_FORMAT,
        policy=describe_policy(policy),
        weights={"file": weights.name, "sha256": file_sha256(weights)},
    )
    _write_json(weights.with_suffix(".json"), out)
    return weights


def _load_tensors(path: Path, sha256: str, where: str) -> dict[str, torch.Tensor]:
    from safetensors import SafetensorError
    from safetensors.torch import load as load_bytes

    try:
        if not path.is_file():  # (a FIFO or device is not read: it could block or never end)
            raise PolicyConfigError(f"{where}: its weights file {path} is missing or not a file")
        size = path.stat().st_size
        if size > MAX_WEIGHTS_BYTES:
            raise PolicyConfigError(
                f"{where}: {path.name} is {size:,} bytes, over the {MAX_WEIGHTS_BYTES:,} allowed"
            )
        data = path.read_bytes()
    except OSError as err:
        raise PolicyConfigError(f"{where}: cannot read {path} ({err.strerror or err})") from None
    if hashlib.sha256(data).hexdigest() != sha256:
        raise PolicyConfigError(
            f"{where}: {path.name} does not match the SHA-256 in the metadata (a truncated or "
            "replaced file)"
        )
    try:
        return load_bytes(data)
    except (SafetensorError, OSError, ValueError, RuntimeError) as err:
        raise PolicyConfigError(f"{path} is not a readable safetensors file ({err})") from None


def _check_tensors(module: torch.nn.Module, tensors: Mapping[str, Any], where: str) -> None:
    """Every tensor the architecture expects, with its exact dtype and shape, and no other."""
    want = module.state_dict()
    missing = sorted(set(want) - set(tensors))
    extra = sorted(set(tensors) - set(want))
    if missing or extra:
        raise PolicyConfigError(
            f"{where}: the weights do not fit the architecture (missing {missing[:3]}, "
            f"unexpected {extra[:3]})"
        )
    for name, ref in want.items():
        got = tensors[name]
        if got.dtype != ref.dtype or tuple(got.shape) != tuple(ref.shape):
            raise PolicyConfigError(
                f"{where}: tensor {name} is {str(got.dtype).replace('torch.', '')} "
                f"{list(got.shape)}, expected {str(ref.dtype).replace('torch.', '')} "
                f"{list(ref.shape)}"
            )
        if got.is_floating_point() and not bool(got.isfinite().all()):
            raise PolicyConfigError(f"{where}: tensor {name} holds NaN or infinite values")


def _load_state(module: torch.nn.Module, tensors: Mapping[str, Any], where: str) -> None:
    _check_tensors(module, tensors, where)
    try:
        module.load_state_dict(dict(tensors), strict=True)
    except RuntimeError as err:
        first = " ".join(str(err).split())[:300]
        raise PolicyConfigError(
            f"{where}: the weights do not fit the architecture ({first})"
        ) from None


def load_policy(path: str | Path) -> ActorCriticPolicy:
    """The policy of a model file, rebuilt from its JSON and weights (nothing executed).

    :param path: ``NAME.safetensors`` (with ``NAME.json``).
    :raises UnsafeFileError: for a legacy ``.zip`` (never unpickled).
    :raises PolicyConfigError: for a missing, damaged, unverified or mismatched file.
    """
    p = Path(path)
    if p.suffix == LEGACY_SUFFIX:
        raise _refuse_pickle(p, "a stable-baselines3 .zip model")
    p = p.with_suffix(WEIGHTS_SUFFIX)
    meta = read_model_meta(p)
    sha = _weights_entry(meta, str(p.with_suffix(".json")), p.name)
    policy = build_policy(meta.get("policy", {}), where=f"{p.with_suffix('.json')} policy")
    _load_state(policy, _load_tensors(p, sha, str(p)), str(p))
    policy.set_training_mode(False)
    return policy


def model_files(directory: Path) -> list[Path]:
    """Checkpoint model files ``step_*.safetensors`` of a directory in step order, with any
    legacy ``step_*.zip`` that has no converted twin (refused when loaded)."""
    new = {p.stem: p for p in directory.glob(f"step_*{WEIGHTS_SUFFIX}")}
    old = {p.stem: p for p in directory.glob(f"step_*{LEGACY_SUFFIX}") if p.stem not in new}
    return [p for _, p in sorted({**old, **new}.items())]


def copy_model(src: Path, dst: Path) -> Path:
    """Copy a model file and its JSON to ``dst`` (suffix set from ``src``); returns the copy."""
    target = dst.with_suffix(src.suffix)
    write_bytes(target, src.read_bytes())  # never through a link at the target
    meta = _read_json(src.with_suffix(".json"))
    if isinstance(meta.get("weights"), dict):
        meta["weights"] = dict(meta["weights"], file=target.name)
    _write_json(target.with_suffix(".json"), meta)
    return target


# ---------------------------------------------------------------------------- resume points
def _optimizer_split(state: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """An optimiser ``state_dict`` as (tensors, JSON-ready rest)."""
    import torch

    tensors: dict[str, Any] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for idx, entry in state["state"].items():
        for key, value in entry.items():
            if isinstance(value, torch.Tensor):
                tensors[f"optimizer.{int(idx)}.{key}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(int(idx)), {})[key] = value
    groups = [
        dict(g, betas=list(g["betas"])) if "betas" in g else dict(g) for g in state["param_groups"]
    ]
    return tensors, {"param_groups": groups, "state_scalars": scalars}


def _optimizer_join(
    tensors: Mapping[str, Any], rest: Mapping[str, Any], where: str
) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {}
    for name, value in tensors.items():
        _, idx, key = name.split(".", 2)
        state.setdefault(int(idx), {})[key] = value
    scalars = rest.get("state_scalars", {})
    groups = rest.get("param_groups")
    if not isinstance(scalars, Mapping) or not isinstance(groups, list) or not groups:
        raise PolicyConfigError(f"{where}: optimizer.param_groups / state_scalars are malformed")
    for idx, entry in scalars.items():
        if not isinstance(entry, Mapping):
            raise PolicyConfigError(f"{where}: optimizer.state_scalars.{idx} is not an object")
        state.setdefault(int(idx), {}).update(entry)
    out_groups = []
    for g in groups:
        if not isinstance(g, Mapping) or not isinstance(g.get("params"), list):
            raise PolicyConfigError(f"{where}: optimizer.param_groups entry is malformed")
        out_groups.append(dict(g, betas=tuple(g["betas"])) if "betas" in g else dict(g))
    return {"state": state, "param_groups": out_groups}


def _numpy_state_json() -> dict[str, Any]:
    st = np.random.get_state(legacy=False)  # noqa: NPY002 - SB3 draws from the global RNG
    assert isinstance(st, dict)
    return {
        "bit_generator": st["bit_generator"],
        "key": [int(k) for k in st["state"]["key"]],
        "pos": int(st["state"]["pos"]),
        "has_gauss": int(st["has_gauss"]),
        "gauss": float(st["gauss"]),
    }


def _numpy_state_of(data: Any, where: str) -> dict[str, Any]:
    ok = (
        isinstance(data, Mapping)
        and data.get("bit_generator") == "MT19937"
        and isinstance(data.get("key"), list)
        and len(data["key"]) == 624
        and all(isinstance(k, int) and 0 <= k < 2**32 for k in data["key"])
        and isinstance(data.get("pos"), int)
        and 0 <= data["pos"] <= 624
        and data.get("has_gauss") in (0, 1)
        and isinstance(data.get("gauss"), int | float)
        and math.isfinite(float(data["gauss"]))
    )
    if not ok:
        raise PolicyConfigError(
            f"{where}: numpy_rng is not an MT19937 state (624 key words, pos, has_gauss, gauss)"
        )
    return {
        "bit_generator": "MT19937",
        "state": {"key": np.asarray(data["key"], dtype=np.uint32), "pos": int(data["pos"])},
        "has_gauss": int(data["has_gauss"]),
        "gauss": float(data["gauss"]),
    }


def save_resume(model: PPO, root: Path, meta: Mapping[str, Any]) -> Path:
    """Write the resume point of ``model`` into the run directory ``root``; returns
    ``resume.json``.  ``meta`` (the model metadata) is stored with it."""
    import torch

    n = int(model.num_timesteps)
    weights = root / f"resume_{n:09d}{WEIGHTS_SUFFIX}"
    opt_tensors, opt_rest = _optimizer_split(model.policy.optimizer.state_dict())
    tensors = {
        f"policy.{k}": v.detach().cpu().contiguous() for k, v in model.policy.state_dict().items()
    }
    tensors.update(opt_tensors)
    tensors["rng.torch"] = torch.get_rng_state()
    _write_tensors(weights, tensors)
    data = dict(meta)
    data.update(
        format=RESUME_FORMAT,
        policy=describe_policy(model.policy),
        weights={"file": weights.name, "sha256": file_sha256(weights)},
        optimizer=opt_rest,
        numpy_rng=_numpy_state_json(),
        counters={
            "num_timesteps": n,
            "n_updates": int(model._n_updates),
            "episode_num": int(model._episode_num),
        },
    )
    path = root / RESUME_JSON
    _write_json(path, data)
    for old in root.glob(f"resume_*{WEIGHTS_SUFFIX}"):
        if old != weights:
            old.unlink(missing_ok=True)
    return path


class ResumePoint:
    """A validated resume point (read by :func:`read_resume`, applied by :func:`load_resume`)."""

    def __init__(self, where: str, data: dict[str, Any], tensors: dict[str, Any]) -> None:
        self.where, self.data, self.tensors = where, data, tensors


#: The largest step / update / episode counter a resume point may hold (a run of 1e12
#: environment steps is ~30 years of this simulator on a large cluster).
MAX_COUNTER = 10**12


def read_resume(root: Path) -> ResumePoint:
    """Read and check a run directory's resume point without changing anything.

    :raises UnsafeFileError: for a legacy pickled resume point (never unpickled).
    :raises PolicyConfigError: if it is missing, truncated or malformed.
    """
    path = root / RESUME_JSON
    data = _read_json(path) if path.exists() else {}
    if data.get("format") != RESUME_FORMAT:
        if (root / "resume.zip").exists():
            raise _refuse_pickle(root, "an old resume point (resume.zip, resume_rng.pkl)")
        raise PolicyConfigError(
            f"--resume {root}: no resume point there (expected {RESUME_JSON}); start a new "
            "run without --resume"
        )
    where = str(path)
    sha = _weights_entry(data, where, None)
    name = Path(data["weights"]["file"]).name
    tensors = _load_tensors(root / name, sha, where)
    if "rng.torch" not in tensors:
        raise PolicyConfigError(f"{where}: {name} has no torch RNG state (rng.torch)")
    _numpy_state_of(data.get("numpy_rng"), where)
    counters = data.get("counters")
    if not isinstance(counters, Mapping):
        raise PolicyConfigError(f"{where}: counters = {counters!r}: expected an object")
    for key in ("num_timesteps", "n_updates", "episode_num"):
        v = counters.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= MAX_COUNTER:
            raise PolicyConfigError(
                f"{where}: counters.{key} = {v!r}: expected an integer in [0, {MAX_COUNTER:.0e}]"
            )
    policy = build_policy(data.get("policy", {}), where=f"{where} policy")
    _load_state(
        policy,
        {k[len("policy.") :]: v for k, v in tensors.items() if k.startswith("policy.")},
        where,
    )
    return ResumePoint(where, data, tensors)


def load_resume(point: ResumePoint, model: PPO) -> PPO:
    """Put a resume point into ``model`` (a fresh PPO of the run's configuration) and restore
    the torch and NumPy RNG states; returns the model to train on."""
    import torch

    t = point.tensors
    _load_state(
        model.policy,
        {k[len("policy.") :]: v for k, v in t.items() if k.startswith("policy.")},
        point.where,
    )
    opt = _optimizer_join(
        {k: v for k, v in t.items() if k.startswith("optimizer.")},
        point.data.get("optimizer", {}),
        point.where,
    )
    try:
        model.policy.optimizer.load_state_dict(opt)
    except (ValueError, KeyError, RuntimeError) as err:
        raise PolicyConfigError(f"{point.where}: optimizer state does not fit ({err})") from None
    c = point.data["counters"]
    model.num_timesteps = int(c["num_timesteps"])
    model._n_updates = int(c["n_updates"])
    model._episode_num = int(c["episode_num"])
    torch.set_rng_state(t["rng.torch"])
    np.random.set_state(_numpy_state_of(point.data["numpy_rng"], point.where))  # noqa: NPY002
    return model
