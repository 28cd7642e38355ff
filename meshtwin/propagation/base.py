"""The simulator interface and its one result type.

Both simulators (the paper's point reflectors and Sionna RT on the meshes) return a
:class:`SimulationResult` per UE position: the angular power profile on the 180-bin grid, the
L2 and L1 beam powers, and the paths. Profiles feed the paper's Eq. 2 and the adaptation alike.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin.beams.array import angle_grid_deg
from meshtwin.constants import ALPHA_HW_DEG

__all__ = ["PATH_KINDS", "SimulationResult", "profile_from_paths", "receiver_response"]

#: Path kinds: "LoS", or one letter per interaction (R specular, S diffuse, T transmission,
#: D diffraction), e.g. "RD"; "P" is a point-reflector bounce.
PATH_KINDS = ("LoS", "R", "S", "T", "D", "P")


@dataclasses.dataclass(frozen=True)
class SimulationResult:
    """What a simulator predicts for one UE position.

    Attributes
    ----------
    profile : ndarray, shape (180,)
        Angular power profile r(alpha_j), alpha_j = -90 + j deg (linear, the simulator's units).
    l2_powers, l1_powers : ndarray, shape (64,), (6,)
        Beam powers (linear): from the profile by Eq. 2 (point mode) or |w^H h|^2 (mesh mode).
    path_azimuth_deg : ndarray, shape (num_paths,)
        Arrival azimuth at the BS from the boresight, counter-clockwise [deg].
    path_power : ndarray, shape (num_paths,)
        Path power (linear).
    path_delay_s : ndarray, shape (num_paths,)
        Delay [s].
    path_kind : tuple of str
        One of :data:`PATH_KINDS` patterns per path.
    path_object : tuple of str
        Name of the (first) twin object each path interacts with; ``""`` for line of sight.
    mode : str
        ``"point"`` or ``"mesh"``.
    path_vertices_m : tuple of ndarray, shape (k_i, 3), optional
        The interaction points of each path in world ENU [m], in order from the UE to the BS
        (k_i = 0 for the line of sight; one point per bounce, the reflector for a point-mode
        path). None when the simulator did not record them (results written before they were).
    """

    profile: NDArray
    l2_powers: NDArray
    l1_powers: NDArray
    path_azimuth_deg: NDArray
    path_power: NDArray
    path_delay_s: NDArray
    path_kind: tuple[str, ...]
    path_object: tuple[str, ...]
    mode: str
    path_vertices_m: tuple[NDArray, ...] | None = None
    path_coefficients: NDArray | None = None

    def __post_init__(self) -> None:
        v = self.path_vertices_m
        if v is not None and len(v) != self.path_power.size:
            raise ValueError(
                f"path_vertices_m has {len(v)} entries for {self.path_power.size} paths"
            )
        c = self.path_coefficients
        if c is not None and (c.ndim != 2 or c.shape[1] != self.path_power.size):
            raise ValueError(
                f"path_coefficients: expected shape (num_antennas, {self.path_power.size}), got "
                f"{c.shape}"
            )

    @property
    def num_paths(self) -> int:
        """Number of paths."""
        return int(self.path_power.size)

    def to_dict(self) -> dict:
        """JSON-ready content (lists); each path has ``vertices_m`` (a list of [x, y, z] [m], UE
        to BS) when the vertices are known."""
        d = {
            "mode": self.mode,
            "angle_grid_deg": angle_grid_deg().tolist(),
            "profile": self.profile.tolist(),
            "l2_powers": self.l2_powers.tolist(),
            "l1_powers": self.l1_powers.tolist(),
            "best_l2_beam": int(np.argmax(self.l2_powers)),
            "best_l1_beam": int(np.argmax(self.l1_powers)),
            "paths": [
                {
                    "azimuth_deg": float(a),
                    "power": float(p),
                    "delay_s": float(d),
                    "kind": k,
                    "object": o,
                }
                for a, p, d, k, o in zip(
                    self.path_azimuth_deg,
                    self.path_power,
                    self.path_delay_s,
                    self.path_kind,
                    self.path_object,
                    strict=True,
                )
            ],
        }
        if self.path_vertices_m is not None:
            for path, v in zip(d["paths"], self.path_vertices_m, strict=True):
                path["vertices_m"] = np.asarray(v, dtype=np.float64).reshape(-1, 3).tolist()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> SimulationResult:
        """The result :meth:`to_dict` describes (``result.json`` files without path vertices
        give ``path_vertices_m=None``)."""
        paths = d.get("paths", [])
        verts = None
        if paths and all("vertices_m" in p for p in paths):
            verts = tuple(np.reshape(np.asarray(p["vertices_m"], float), (-1, 3)) for p in paths)
        return cls(
            profile=np.asarray(d["profile"], dtype=np.float64),
            l2_powers=np.asarray(d["l2_powers"], dtype=np.float64),
            l1_powers=np.asarray(d["l1_powers"], dtype=np.float64),
            path_azimuth_deg=np.array([p["azimuth_deg"] for p in paths], dtype=np.float64),
            path_power=np.array([p["power"] for p in paths], dtype=np.float64),
            path_delay_s=np.array([p["delay_s"] for p in paths], dtype=np.float64),
            path_kind=tuple(p["kind"] for p in paths),
            path_object=tuple(p["object"] for p in paths),
            mode=d["mode"],
            path_vertices_m=verts,
        )


def receiver_response(
    delta_deg: NDArray, alpha_hw_deg: float = ALPHA_HW_DEG, squared: bool = False
) -> NDArray:
    """The receiver's angular impulse response s(a) = sinc(a / alpha_HW) (numpy's normalised
    sinc), or its square. Any shape in, same shape out."""
    s = np.sinc(np.asarray(delta_deg, dtype=np.float64) / float(alpha_hw_deg))
    return s * s if squared else s


def profile_from_paths(
    azimuth_deg: NDArray,
    power: NDArray,
    alpha_hw_deg: float = ALPHA_HW_DEG,
    squared: bool = False,
    chunk: int = 4096,
) -> NDArray:
    """Deltas of weight ``power`` at their exact azimuths, convolved with the receiver response.

    Parameters
    ----------
    azimuth_deg, power : ndarray, shape (..., num_paths)
    alpha_hw_deg : float
    squared : bool
        sinc^2 instead of sinc.
    chunk : int
        Samples processed at once (memory: chunk x num_paths x 180 doubles).

    Returns
    -------
    ndarray, shape (..., 180)
        r(alpha_j) = sum_p power_p s(alpha_j - alpha_p).

    Notes
    -----
    sin(pi (alpha_j - alpha_p) / alpha_HW) is expanded as sin a_j cos b_p - cos a_j sin b_p, so
    only O(paths + 180) sines are evaluated per sample; the result equals ``np.sinc`` to rounding.
    """
    az = np.asarray(azimuth_deg, dtype=np.float64)
    pw = np.asarray(power, dtype=np.float64)
    az, pw = np.broadcast_arrays(az, pw)
    lead = az.shape[:-1]
    az2 = az.reshape(-1, az.shape[-1])
    pw2 = pw.reshape(-1, pw.shape[-1])
    a = np.pi * angle_grid_deg() / float(alpha_hw_deg)  # (180,)
    sin_a, cos_a = np.sin(a), np.cos(a)
    out = np.empty((az2.shape[0], a.size))
    for k in range(0, az2.shape[0], int(chunk)):
        b = np.pi * az2[k : k + chunk] / float(alpha_hw_deg)  # (n, P)
        num = sin_a * np.cos(b)[..., None] - cos_a * np.sin(b)[..., None]  # (n, P, 180)
        den = a - b[..., None]
        small = np.abs(den) < 1e-9
        s = np.where(small, 1.0, num / np.where(small, 1.0, den))
        if squared:
            s = s * s
        out[k : k + chunk] = np.einsum("np,npj->nj", pw2[k : k + chunk], s)
    return out.reshape(lead + (a.size,))
