"""A policy directory: the trained actor alone, as ``evaluate.py`` and the policy tools read it.

It holds ``policy.json`` (format, version, the training config and notes, as JSON) and
``actor/`` (the actor's parameters through orbax); ``export_policy`` writes one, and the
released policies under ``checkpoints/`` are such directories. Loading never runs code.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jax
import orbax.checkpoint as ocp

from snntd3_jax.config import TrainConfig
from snntd3_jax.files import CheckpointError, first_line, jsonable, write_text_atomic

POLICY_FORMAT = "snntd3_jax-policy"
POLICY_VERSION = 2  # 2: the config by section; 1 (a flat config) is still read
READABLE_VERSIONS = (1, 2)


def _abstract(tree):
    return jax.tree.map(ocp.utils.to_shape_dtype_struct, tree)


def export_policy(policy_dir: str | Path, config: TrainConfig, actor_params, info: dict[str, Any] | None = None) -> Path:
    """Writes the actor alone (parameters through orbax, config and notes as JSON)."""
    policy_dir = Path(policy_dir).resolve()
    policy_dir.mkdir(parents=True, exist_ok=True)
    actor_dir = policy_dir / "actor"
    checkpointer = ocp.StandardCheckpointer()
    checkpointer.save(actor_dir, jax.device_get(actor_params), force=True)
    checkpointer.wait_until_finished()
    meta = {"format": POLICY_FORMAT, "version": POLICY_VERSION, "config": config.to_dict(), "info": info or {}}
    write_text_atomic(policy_dir / "policy.json", json.dumps(jsonable(meta), indent=2, sort_keys=True) + "\n")
    return policy_dir


def read_policy_meta(policy_dir: str | Path) -> dict[str, Any]:
    path = Path(policy_dir) / "policy.json"
    try:
        meta = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{path} is not a readable policy file: {first_line(err)}") from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise CheckpointError(f"{path} is not a snntd3_jax policy (format {meta.get('format') if isinstance(meta, dict) else None!r})")
    if meta.get("version") not in READABLE_VERSIONS:
        raise CheckpointError(f"{path} has policy version {meta.get('version')!r}, this code reads "
                              f"{', '.join(map(str, READABLE_VERSIONS))}")
    return meta


def restore_policy_params(policy_dir: str | Path, template_params):
    actor_dir = Path(policy_dir).resolve() / "actor"
    try:
        return ocp.StandardCheckpointer().restore(actor_dir, _abstract(template_params))
    except Exception as err:
        raise CheckpointError(f"cannot read the actor parameters in {actor_dir}: {first_line(err)}") from None
