"""Type stubs of the compiled engine ``distoxcal._core``."""

from typing import Any

import numpy as np
import numpy.typing as npt

FV: float
FM: float
FN: float
MIN_EPS: float
MIN_MAX_ITERATIONS: int
MIN_SHOTS: int

class DistoxcalError(Exception):
    exit_code: int
    http_status: int

class ArgumentError(DistoxcalError): ...
class EngineError(DistoxcalError): ...
class DegenerateInputError(EngineError): ...
class TooFewShotsError(EngineError): ...
class TooFewGroupedError(EngineError): ...
class NonFiniteReadingError(EngineError): ...
class BlockLengthError(EngineError): ...
class LengthMismatchError(EngineError): ...
class TooFewToGroupError(EngineError): ...
class SingularMatrixError(EngineError): ...

def fit(
    raw: npt.NDArray[np.float64],
    groups: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
    *,
    algorithm: str = "linear",
    eps: float = 1e-6,
    max_iterations: int = 200,
    beta: float = 3.0,
    gamma: float = 0.05,
    loss: str = "soft_l1",
    f_scale: float = 3.0,
    bound: bool = True,
    outlier_threshold: float = 25.0,
    crossval: bool = False,
    raw2: npt.NDArray[np.float64] | None = None,
    sensor_set: int = 1,
) -> dict[str, Any]: ...
def min_residuals(
    raw: npt.NDArray[np.float64],
    groups: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
    params: npt.NDArray[np.float64],
    *,
    beta: float = 3.0,
    gamma: float = 0.05,
) -> npt.NDArray[np.float64]: ...
def min_params(coefficients: npt.NDArray[np.float64], d: float) -> npt.NDArray[np.float64]: ...
def assign_groups(
    raw: npt.NDArray[np.float64],
    groups: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
    policy: str,
    *,
    start: int | None = None,
    tolerance: float = 40.0,
) -> npt.NDArray[np.int64]: ...
def group_runs(
    groups: npt.NDArray[np.int64], in_fit: npt.NDArray[np.bool_]
) -> list[list[int]]: ...
def shot_flags(
    raw: npt.NDArray[np.float64], raw2: npt.NDArray[np.float64] | None = None
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]: ...
def angles(gm: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]: ...
def encode_block(coefficients: npt.NDArray[np.float64]) -> bytes: ...
def decode_block(block: bytes) -> list[npt.NDArray[np.float64]]: ...
def apply(
    raw: npt.NDArray[np.float64], coefficients: npt.NDArray[np.float64]
) -> npt.NDArray[np.float64]: ...
def decode_words(words: npt.NDArray[np.uint16]) -> npt.NDArray[np.int64]: ...
def coverage_grid() -> tuple[list[int], npt.NDArray[np.float64]]: ...
def coverage(
    raw: npt.NDArray[np.float64],
    groups: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
    kind: str,
    coefficients: npt.NDArray[np.float64] | None = None,
) -> tuple[float, npt.NDArray[np.float64]]: ...
_ShotArrays = tuple[npt.NDArray[np.float64], npt.NDArray[np.int64], npt.NDArray[np.int8]]

def validate(
    a: _ShotArrays, ca: npt.NDArray[np.float64], b: _ShotArrays, cb: npt.NDArray[np.float64]
) -> dict[str, Any]: ...
def sensor_difference(
    raw: npt.NDArray[np.float64],
    raw2: npt.NDArray[np.float64],
    groups: npt.NDArray[np.int64],
    status: npt.NDArray[np.int8],
    c1: npt.NDArray[np.float64],
    c2: npt.NDArray[np.float64],
) -> npt.NDArray[np.float64]: ...
def diagnostics(
    raw: npt.NDArray[np.float64], coefficients: npt.NDArray[np.float64]
) -> dict[str, npt.NDArray[np.float64]]: ...
def check_survey(
    from_: list[str],
    to: list[str],
    length: list[float],
    azimuth: list[float],
    clino: list[float],
    *,
    roll_spread_deg: float = 0.5,
    back_deg: float = 1.0,
) -> dict[str, Any]: ...
def raw_check(
    raw: npt.NDArray[np.float64],
    status: npt.NDArray[np.int8],
    legs: list[str],
    back: list[bool],
    coefficients: npt.NDArray[np.float64],
) -> dict[str, Any]: ...
