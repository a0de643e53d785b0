"""Convert your own old stable-baselines3 ``.zip`` policy into tethernet's pickle-free form.

    python docs/convert_legacy_model.py runs/ppo/best_model.zip [more.zip ...]

writes ``best_model.safetensors`` + ``best_model.json`` beside each ``.zip`` (weights copied
bit for bit; the JSON records the old file's SHA-256 under ``converted_from``).

**This script unpickles the zip** (``PPO.load`` does), so a crafted file runs arbitrary code:
run it only on files you made yourself.  That is why it lives here, outside the ``tethernet``
packages: nothing tethernet loads ever unpickles (docs/safety.md).  An old pickled resume point
(``resume.zip`` + ``resume_rng.pkl``) cannot be converted; start that run afresh.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def convert(zip_path: Path) -> Path:
    """Convert one trusted ``NAME.zip`` (with its ``NAME.json``); returns the new weights."""
    from stable_baselines3 import PPO

    from policy.serialization import MODEL_FORMAT, file_sha256, save_policy

    meta_path = zip_path.with_suffix(".json")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    if meta.get("format") != "tethernet-policy/1":
        raise SystemExit(f"{meta_path}: format {meta.get('format')!r}, expected tethernet-policy/1")
    policy = PPO.load(zip_path, device="cpu").policy  # unpickles: your own files only
    meta.update(
        format=MODEL_FORMAT, converted_from={"file": zip_path.name, "sha256": file_sha256(zip_path)}
    )
    return save_policy(policy, zip_path.with_suffix(".safetensors"), meta)


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__, file=sys.stderr)
        return 2
    for name in argv:
        print(convert(Path(name)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
