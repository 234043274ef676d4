"""Export the actor alone for deployment: ``torch.export`` (.pt2) or TorchScript (.pt).

The exported module maps (depth (B, 1, S, S) in [0, 1], state (B, state_dim)) to the deterministic
physical action (B, action_dim) (m/s, rad/s), or (B, 1) action index for discrete actors. Inputs are
what ``Policy.prepare`` produces; run ``preprocess.depth_to_input`` on raw metres first.
ONNX is not offered: the ``onnx`` package is not a project dependency.
"""

from __future__ import annotations

from pathlib import Path

import torch

from dacsac_policy.policy import Policy


def export_torchscript(policy: Policy, path: str | Path) -> Path:
    """Trace the policy's actor and save it to ``path`` (a ``.pt`` TorchScript archive)."""
    path = Path(path)
    cfg = policy.config.encoder
    depth = torch.rand(1, 1, cfg.input_size, cfg.input_size)
    actor = policy.actor.eval()
    with torch.no_grad():
        if cfg.state_dim:
            state = torch.zeros(1, cfg.state_dim)
            traced = torch.jit.trace(actor, (depth, state))
        else:
            traced = torch.jit.trace(actor, (depth,))
    traced.save(str(path))
    return path


def load_torchscript(path: str | Path) -> torch.jit.ScriptModule:
    """Load an archive written by ``export_torchscript`` (CPU)."""
    return torch.jit.load(str(path), map_location="cpu")


def export_program(policy: Policy, path: str | Path) -> Path:
    """Export the actor with ``torch.export`` and save the ExportedProgram to ``path`` (``.pt2``).

    The batch dimension is dynamic. Load with ``load_program(path)`` (a callable module).
    """
    path = Path(path)
    cfg = policy.config.encoder
    actor = policy.actor.eval()
    batch = torch.export.Dim("batch", min=1, max=4096)
    depth = torch.rand(2, 1, cfg.input_size, cfg.input_size)
    if cfg.state_dim:
        args: tuple[torch.Tensor, ...] = (depth, torch.zeros(2, cfg.state_dim))
        shapes: tuple[dict[int, object], ...] = ({0: batch}, {0: batch})
    else:
        args, shapes = (depth,), ({0: batch},)
    program = torch.export.export(actor, args, dynamic_shapes=shapes)
    torch.export.save(program, str(path))
    return path


def load_program(path: str | Path) -> torch.nn.Module:
    """Load a ``.pt2`` written by ``export_program`` as a callable module."""
    return torch.export.load(str(path)).module()
