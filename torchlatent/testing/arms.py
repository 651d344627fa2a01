"""Random serial arms as MJCF files, and smooth joint paths inside their limits.

An arm of ``random_arm_xml(seed)`` is a chain of 5 + seed % 3 hinge joints that no one tuned: link
lengths 0.08-0.35 m along random directions, each body turned by random Euler angles, joint
axes random unit vectors, joints limited (random ranges of 1-5.6 rad, not centred on zero) or
continuous, joint ``pos`` offsets, capsule links with mass, and the ee either a site on the last
body or the last body itself. The same seed gives the same file.

Example:
    >>> path, ee = write_random_arm(tmp_dir, seed=3)
    >>> arm = Arm.from_mjcf(path, ee)
    >>> q = random_joint_path(arm.joint_limits, 60, seed=0)          # (60, n), inside the limits
    >>> targets = arm.fk(q)                                          # reachable by construction
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import torch

from torchlatent._checks import DTYPE


def random_arm_xml(seed: int) -> tuple[str, str]:
    """(MJCF text, ee name) of a random arm; see the module docstring."""
    rng = np.random.default_rng(seed)
    n = 5 + seed % 3
    site_ee = bool(rng.integers(2))
    fmt = lambda v: " ".join(f"{x:.6f}" for x in v)
    lines, closing = [], []
    offset = np.array([0.0, 0.0, 0.1])
    for j in range(n):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        euler = rng.uniform(-math.pi, math.pi, 3) * (rng.random() < 0.6)
        link = rng.normal(size=3)
        link *= rng.uniform(0.08, 0.35) / np.linalg.norm(link)
        if rng.random() < 0.7:
            centre, half = rng.uniform(-1.0, 1.0), rng.uniform(0.5, 2.8)
            limit = f' range="{centre - half:.4f} {centre + half:.4f}"'
        else:
            limit = ' limited="false"'
        joint_pos = rng.uniform(-0.03, 0.03, 3) * (rng.random() < 0.4)
        indent = "  " * (j + 2)
        lines.append(f'{indent}<body name="link{j}" pos="{fmt(offset)}" euler="{fmt(euler)}">')
        lines.append(f'{indent}  <joint name="j{j}" axis="{fmt(axis)}" pos="{fmt(joint_pos)}"{limit}/>')
        mass = 1.5 - 0.15 * j
        lines.append(f'{indent}  <geom type="capsule" fromto="0 0 0 {fmt(link)}" size="0.02" mass="{mass:.3f}"/>')
        closing.append(f"{indent}</body>")
        offset = link
    indent = "  " * (n + 2)
    if site_ee:
        lines.append(f'{indent}<site name="tip" pos="{fmt(offset)}"/>')
        ee = "tip"
    else:
        hand = '<geom type="sphere" size="0.02" mass="0.1"/>'
        lines.append(f'{indent}<body name="hand" pos="{fmt(offset)}">{hand}</body>')
        ee = "hand"
    body = "\n".join(lines + closing[::-1])
    xml = f"""<mujoco model="random_arm_{seed}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>
  <default><geom contype="0" conaffinity="0"/><joint damping="0.2" armature="0.01"/></default>
  <worldbody>
{body}
  </worldbody>
</mujoco>
"""
    return xml, ee


def write_random_arm(directory, seed: int) -> tuple[Path, str]:
    """Write ``random_arm_<seed>.xml`` into ``directory``; returns its path and the ee name."""
    xml, ee = random_arm_xml(seed)
    path = Path(directory) / f"random_arm_{seed}.xml"
    path.write_text(xml)
    return path, ee


def random_joint_path(limits, n_points: int, seed: int, n_via: int = 2, spread: float = 1.0,
                      margin: float = 0.02) -> torch.Tensor:
    """A smooth (n_points, n) joint path inside ``limits`` (2, n): quintic smoothstep blends (zero
    velocity and acceleration at the joins) through ``n_via`` + 1 postures. The first is drawn
    uniformly within the limits shrunk by ``margin`` of their width (unlimited joints: within one
    turn of zero); each next one moves every joint by at most ``spread`` (rad) from the one before,
    within the same bounds. No joint moves more than 1.875 spread n_via / (n_points - 1) between
    consecutive points (the blend's peak speed)."""
    limits = torch.as_tensor(limits, dtype=DTYPE)
    g = torch.Generator().manual_seed(int(seed))
    n = limits.shape[1]
    lower, upper = limits
    finite = torch.isfinite(lower) & torch.isfinite(upper)
    width = torch.where(finite, upper - lower, torch.zeros(n, dtype=DTYPE))
    lo = torch.where(finite, lower + margin * width, torch.full((n,), -math.pi, dtype=DTYPE))
    hi = torch.where(finite, upper - margin * width, torch.full((n,), math.pi, dtype=DTYPE))
    uniform = lambda a, b: a + (b - a) * torch.rand(n, generator=g, dtype=DTYPE)
    via = [uniform(lo, hi)]
    for _ in range(n_via):
        via.append(uniform(torch.maximum(lo, via[-1] - spread), torch.minimum(hi, via[-1] + spread)))
    via = torch.stack(via)
    s = torch.linspace(0, n_via, n_points, dtype=DTYPE)
    k = torch.clamp(s.floor().long(), max=n_via - 1)
    u = s - k
    blend = (u**3 * (10 - 15 * u + 6 * u**2))[:, None]
    return via[k] + blend * (via[k + 1] - via[k])
