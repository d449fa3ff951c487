"""The identified linear model in delay coordinates, and its versioned `.npz` file.

    model = fit_dmdc(y, u, q=50, ts_s=0.03)          # see rig.sysid.dmdc
    model.save("models/n50.npz")
    model = LinearModel.load("models/n50.npz")       # ModelFileError on any problem
    model.check_compatible(0.03, ("v_n", "swing_n"), ("acc_sp_n",))
    x0 = model.initial_state(y_hist)                 # y_hist: (>= q, ny), oldest first
    y_pred = model.predict(x0, u_future)             # (N, ny)

State and units. x_k = [y_k; y_{k-1}; ...; y_{k-q+1}] - y_mean (each block), n = q*ny, in
deviation coordinates; x_{k+1} = A x_k + B (u_k - u_mean); y_k = C x_k + y_mean with
C = [I_ny 0 ... 0] (the newest output block). `predict` and `initial_state` take and return
physical (mean-included) inputs and outputs; only x is in deviation coordinates.

File format (format_version 1): a NumPy `.npz` (zip) that loads with `allow_pickle=False`,
holding float64 arrays `A` (n, n), `B` (n, nu), `C` (ny, n), `y_mean` (ny,), `u_mean` (nu,) and a
0-d unicode array `meta` holding a JSON object: format ("hitl-rig.linear-model"),
format_version, method, ts_s, q, p, ny, nu, output_names, input_names, fit, sources,
rig_version, created_utc.
"""

from __future__ import annotations

import datetime as _dt
import io
import json
import math
import os
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rig import __version__ as _rig_version
from rig.errors import ModelFileError
from rig.sysid.embedding import as_2d, stack_state

__all__ = ["FORMAT_NAME", "FORMAT_VERSION", "LinearModel", "METHODS", "output_selector"]

FORMAT_NAME = "hitl-rig.linear-model"
FORMAT_VERSION = 1
METHODS = ("dmdc", "havokc")
_ARRAYS = ("A", "B", "C", "y_mean", "u_mean")
_META_KEYS = (
    "format_version", "method", "ts_s", "q", "p", "ny", "nu", "output_names",
    "input_names", "fit", "sources", "rig_version", "created_utc",
)  # fmt: skip


def _utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def output_selector(ny: int, q: int) -> NDArray[np.float64]:
    """C = [I_ny 0 ... 0]: picks y_k (the newest block) out of the delay state."""
    C = np.zeros((ny, q * ny))
    C[:, :ny] = np.eye(ny)
    return C


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _shape_problem(
    A: NDArray, B: NDArray, C: NDArray, y_mean: NDArray, u_mean: NDArray,
    q: int, ny: int, nu: int, output_names: Sequence[str], input_names: Sequence[str],
) -> str | None:  # fmt: skip
    """The first inconsistency between arrays and dimensions, or None."""
    if q < 1 or ny < 1 or nu < 1:
        return f"q, ny, nu must be >= 1, got q={q}, ny={ny}, nu={nu}"
    n = q * ny
    expected = {"A": (n, n), "B": (n, nu), "C": (ny, n), "y_mean": (ny,), "u_mean": (nu,)}
    arrays = {"A": A, "B": B, "C": C, "y_mean": y_mean, "u_mean": u_mean}
    for name, shape in expected.items():
        if arrays[name].shape != shape:
            return (
                f"{name} has shape {arrays[name].shape} but q={q}, ny={ny}, nu={nu} "
                f"require {shape}"
            )
        if not np.all(np.isfinite(arrays[name])):
            return f"{name} contains NaN or inf"
    if len(output_names) != ny:
        return f"{len(output_names)} output_names for ny = {ny}"
    if len(input_names) != nu:
        return f"{len(input_names)} input_names for nu = {nu}"
    return None


@dataclass(eq=False)
class LinearModel:
    """x_{k+1} = A x_k + B (u_k - u_mean), y_k = C x_k + y_mean, state in delay coordinates.

    A (n, n), B (n, nu), C (ny, n) with n = q*ny; ts_s sample time (s); p the SVD rank used
    by the fit; method "dmdc" or "havokc"; fit holds metrics (JSON-able); sources the
    recordings it came from ({"path", "sha256"}). `file_path` is where it was loaded from
    (not saved, not compared).
    """

    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    ts_s: float
    q: int
    p: int
    ny: int
    nu: int
    method: str
    output_names: tuple[str, ...] = ("v_n", "swing_n")
    input_names: tuple[str, ...] = ("acc_sp_n",)
    y_mean: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    u_mean: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    fit: dict[str, Any] = field(default_factory=dict)
    sources: list[dict[str, str]] = field(default_factory=list)
    rig_version: str = _rig_version
    created_utc: str = field(default_factory=_utc_now)
    format_version: int = FORMAT_VERSION
    file_path: str | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        self.A = np.asarray(self.A, dtype=np.float64)
        self.B = np.asarray(self.B, dtype=np.float64)
        self.C = np.asarray(self.C, dtype=np.float64)
        if self.y_mean.size == 0 and self.ny > 0:
            self.y_mean = np.zeros(self.ny)
        if self.u_mean.size == 0 and self.nu > 0:
            self.u_mean = np.zeros(self.nu)
        self.y_mean = np.asarray(self.y_mean, dtype=np.float64)
        self.u_mean = np.asarray(self.u_mean, dtype=np.float64)
        self.output_names = tuple(str(s) for s in self.output_names)
        self.input_names = tuple(str(s) for s in self.input_names)
        self.ts_s = float(self.ts_s)
        self.q, self.p, self.ny, self.nu = int(self.q), int(self.p), int(self.ny), int(self.nu)
        if self.method not in METHODS:
            raise ValueError(f"method: expected one of {METHODS}, got {self.method!r}")
        if not (math.isfinite(self.ts_s) and self.ts_s > 0):
            raise ValueError(f"ts_s: expected a number > 0, got {self.ts_s}")
        problem = _shape_problem(
            self.A, self.B, self.C, self.y_mean, self.u_mean, self.q, self.ny, self.nu,
            self.output_names, self.input_names,
        )  # fmt: skip
        if problem:
            raise ValueError(problem)

    def __eq__(self, other: object) -> bool:
        """Equal arrays (exactly) and equal metadata; file_path is ignored."""
        if not isinstance(other, LinearModel):
            return NotImplemented
        arrays = ("A", "B", "C", "y_mean", "u_mean")
        return all(np.array_equal(getattr(self, k), getattr(other, k)) for k in arrays) and (
            self._meta() == other._meta()
        )

    __hash__ = None  # type: ignore[assignment]  # mutable, compared by value

    # ------------------------------------------------------------------ dynamics
    @property
    def n(self) -> int:
        """State dimension q*ny."""
        return self.q * self.ny

    def initial_state(self, y_hist: ArrayLike) -> NDArray[np.float64]:
        """x from the q most recent rows of y_hist ((>= q, ny), oldest first), means removed."""
        y2 = as_2d(y_hist, "y_hist")
        if y2.shape[1] != self.ny:
            raise ValueError(f"y_hist: expected {self.ny} columns, got {y2.shape[1]}")
        return stack_state(y2 - self.y_mean, self.q)

    def predict(self, x0: ArrayLike, u_seq: ArrayLike) -> NDArray[np.float64]:
        """Open-loop outputs after each input: row i = y_{k+1+i} for x0 = x_k, u_seq[i] = u_{k+i}.

        u_seq (N, nu) (or (N,) when nu = 1) is physical; the result (N, ny) is physical.
        """
        x = np.asarray(x0, dtype=np.float64).reshape(-1)
        if x.shape != (self.n,):
            raise ValueError(f"x0: expected shape ({self.n},), got {x.shape}")
        u2 = as_2d(u_seq, "u_seq")
        if u2.shape[1] != self.nu:
            raise ValueError(f"u_seq: expected {self.nu} columns, got {u2.shape[1]}")
        Bu = (u2 - self.u_mean) @ self.B.T  # (N, n)
        out = np.empty((u2.shape[0], self.ny))
        A = self.A
        with np.errstate(over="ignore", invalid="ignore"):
            for i in range(u2.shape[0]):
                x = A @ x + Bu[i]
                out[i] = self.C @ x
        return out + self.y_mean

    def eigvals(self) -> NDArray[np.complex128]:
        """Eigenvalues of A (discrete time)."""
        return np.linalg.eigvals(self.A)

    def spectral_radius(self) -> float:
        """max |eig(A)|; < 1 means the open-loop prediction cannot diverge."""
        return float(np.max(np.abs(self.eigvals())))

    # ------------------------------------------------------------------ checks
    def _where(self) -> str:
        return f"model {self.file_path}" if self.file_path else "model (in memory)"

    def check_compatible(
        self, ts_s: float, output_names: Sequence[str], input_names: Sequence[str]
    ) -> None:
        """Raise ModelFileError naming the first mismatch with the profile."""
        if not math.isclose(self.ts_s, float(ts_s), rel_tol=1e-9, abs_tol=1e-12):
            raise ModelFileError(
                f"{self._where()}: Ts {self.ts_s:g} s does not match the profile's "
                f"{float(ts_s):g} s"
            )
        if tuple(output_names) != self.output_names:
            raise ModelFileError(
                f"{self._where()}: outputs {list(self.output_names)} do not match the "
                f"profile's {list(output_names)}"
            )
        if tuple(input_names) != self.input_names:
            raise ModelFileError(
                f"{self._where()}: inputs {list(self.input_names)} do not match the "
                f"profile's {list(input_names)}"
            )

    # ------------------------------------------------------------------ file
    def _meta(self) -> dict[str, Any]:
        return {
            "format": FORMAT_NAME,
            "format_version": self.format_version,
            "method": self.method,
            "ts_s": self.ts_s,
            "q": self.q,
            "p": self.p,
            "ny": self.ny,
            "nu": self.nu,
            "output_names": list(self.output_names),
            "input_names": list(self.input_names),
            "fit": _jsonable(self.fit),
            "sources": _jsonable(self.sources),
            "rig_version": self.rig_version,
            "created_utc": self.created_utc,
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model to `path` (written to `path.<pid>.part`, then renamed). Returns the path."""
        target = Path(path)
        target.parent.mkdir(parents=True, exist_ok=True)
        meta = json.dumps(self._meta(), allow_nan=True, sort_keys=True)
        buf = io.BytesIO()
        np.savez(
            buf, A=self.A, B=self.B, C=self.C, y_mean=self.y_mean, u_mean=self.u_mean,
            meta=np.array(meta),
        )  # fmt: skip
        tmp = target.with_name(f"{target.name}.{os.getpid()}.part")  # two builders never share one
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, target)
        return target

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> LinearModel:
        """Read a model file; any problem raises ModelFileError with a one-line message."""
        where = f"model {os.fspath(path)}"
        if not Path(path).is_file():
            raise ModelFileError(f"{where}: file not found")
        try:
            loaded = np.load(path, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise ModelFileError(f"{where}: not an .npz model file (a bare .npy array)")
            with loaded as z:
                names = set(z.files)
                if "meta" not in names:
                    raise ModelFileError(f"{where}: missing 'meta' (not a rig model file)")
                for key in _ARRAYS:
                    if key not in names:
                        raise ModelFileError(f"{where}: missing array '{key}'")
                arrays = {key: np.asarray(z[key]) for key in _ARRAYS}
                meta_raw = z["meta"]
        except ModelFileError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise ModelFileError(
                f"{where}: not a valid .npz model file ({type(exc).__name__}: {_one_line(exc)})"
            ) from None
        try:
            meta = json.loads(str(meta_raw[()]))
        except (ValueError, TypeError, IndexError) as exc:
            raise ModelFileError(f"{where}: metadata is not JSON ({_one_line(exc)})") from None
        if not isinstance(meta, dict):
            raise ModelFileError(f"{where}: metadata is not a JSON object")
        if meta.get("format") != FORMAT_NAME:
            raise ModelFileError(f"{where}: not a rig model file (format {meta.get('format')!r})")
        if "format_version" not in meta:
            raise ModelFileError(f"{where}: missing format_version")
        if meta["format_version"] != FORMAT_VERSION:
            raise ModelFileError(
                f"{where}: format_version {meta['format_version']!r} is not supported "
                f"(this rig reads {FORMAT_VERSION})"
            )
        for key in _META_KEYS:
            if key not in meta:
                raise ModelFileError(f"{where}: missing metadata key '{key}'")
        for key in ("A", "B", "C", "y_mean", "u_mean"):
            if arrays[key].dtype.kind not in "fiu":
                raise ModelFileError(f"{where}: {key} is not a numeric array")
        try:
            q, ny, nu = int(meta["q"]), int(meta["ny"]), int(meta["nu"])
            problem = _shape_problem(
                arrays["A"], arrays["B"], arrays["C"], arrays["y_mean"], arrays["u_mean"],
                q, ny, nu, meta["output_names"], meta["input_names"],
            )  # fmt: skip
        except (TypeError, ValueError) as exc:
            raise ModelFileError(
                f"{where}: bad dimensions in metadata ({_one_line(exc)})"
            ) from None
        if problem:
            raise ModelFileError(f"{where}: {problem}")
        if not np.array_equal(arrays["C"], output_selector(ny, q)):
            raise ModelFileError(f"{where}: C does not select the newest outputs")
        try:
            return cls(
                A=arrays["A"], B=arrays["B"], C=arrays["C"], ts_s=meta["ts_s"], q=q,
                p=meta["p"], ny=ny, nu=nu, method=meta["method"],
                output_names=tuple(meta["output_names"]),
                input_names=tuple(meta["input_names"]),
                y_mean=arrays["y_mean"], u_mean=arrays["u_mean"], fit=dict(meta["fit"]),
                sources=[dict(s) for s in meta["sources"]],
                rig_version=str(meta["rig_version"]), created_utc=str(meta["created_utc"]),
                format_version=int(meta["format_version"]), file_path=os.fspath(path),
            )  # fmt: skip
        except (TypeError, ValueError) as exc:
            raise ModelFileError(f"{where}: {_one_line(exc)}") from None
