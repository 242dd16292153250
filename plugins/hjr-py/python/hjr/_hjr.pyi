"""Type stubs of the Rust extension `hjr._hjr` (the Pythonic API is `hjr`)."""

from os import PathLike
from typing import Optional, Tuple, Union

import numpy as np

class HjrError(ValueError):
    """A config, data file or argument hjr cannot use; `str(e)` is the command line's message."""

    key: str
    message: str
    kind: str

class Problem:
    name: str
    mode: str
    report_json: str
    states: list[int]
    @property
    def values(self) -> np.ndarray: ...
    @property
    def axes(self) -> list[np.ndarray]: ...
    def value_at(self, x: np.ndarray) -> Union[float, np.ndarray]: ...
    def gradient_at(self, x: np.ndarray) -> np.ndarray: ...

class Solution:
    dir: str
    problems: list[Problem]
    state_names: list[str]
    report_json: str

class SafetyFilter:
    state_dim: int
    control_dim: int
    def __init__(self, dir: Union[str, PathLike[str]], kind: str = "switch", margin: float = 0.0) -> None: ...
    def filter(
        self, x: np.ndarray, u_nominal: np.ndarray, level: float = 0.0
    ) -> Tuple[np.ndarray, Union[bool, np.ndarray], Union[float, np.ndarray]]: ...

class Gp:
    report_json: str
    def predict(self, x: np.ndarray) -> list[np.ndarray]: ...

def gp_fit(
    data: Union[str, PathLike[str]],
    inputs: list[int],
    confidence: float = 3.0,
    covariance: str = "squared_exponential",
    mean: str = "zero",
    restarts: int = 4,
    seed: int = 0,
    max_samples: int = 2000,
) -> Gp: ...
def solve_to(text: str, source: str, overrides: list[str], out: Union[str, PathLike[str]]) -> str: ...
def load(dir: Union[str, PathLike[str]]) -> Solution: ...
def verify(
    dir: Union[str, PathLike[str]],
    name: Optional[str] = None,
    samples: int = 1000,
    horizon: Optional[float] = None,
    disturbance: str = "worst",
    margin: float = 0.0,
    seed: int = 0,
    control_period: float = 0.01,
) -> str: ...
def version() -> str: ...
