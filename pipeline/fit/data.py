"""Reading and checking the spreading table (contracts.md, ``pipeline fit``).

Columns: ``radius_mm``, ``spreading_mm`` and ``velocity_m_s`` or ``weber``;
optional ``series``, ``liquid_density_kg_m3``, ``surface_tension_n_m`` and the
one-sigma uncertainties ``spreading_err_mm``, ``velocity_err_m_s``,
``radius_err_mm``.

Rules (docs/fit.md): a missing column, a non-numeric, infinite or negative
value, or an empty uncertainty is an error naming the column and rows; a row
whose required value is empty is dropped with a warning that lists it; an empty
density or surface tension takes the default with a warning.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline.errors import InputError
from pipeline.fit.model import DEFAULT_DENSITY_KG_M3, DEFAULT_SURFACE_TENSION_N_M, weber_number

REQUIRED = ("radius_mm", "spreading_mm")
SPEED_COLUMNS = ("velocity_m_s", "weber")
ERROR_COLUMNS = ("spreading_err_mm", "velocity_err_m_s", "radius_err_mm")
PROPERTY_COLUMNS = {"liquid_density_kg_m3": DEFAULT_DENSITY_KG_M3, "surface_tension_n_m": DEFAULT_SURFACE_TENSION_N_M}

#: Relative disagreement between a given ``weber`` and rho U^2 R / gamma that earns a warning.
WEBER_MISMATCH = 0.01


@dataclass(frozen=True)
class FitData:
    """A checked spreading table, ready to fit.

    Attributes (N points, K series)
    -------------------------------
    spreading_mm, radius_mm, weber : ndarray, shape (N,)
        Delta (mm), R (mm), We.
    velocity_m_s : ndarray, shape (N,) or None
        U (m/s) where the table gave it.
    series : ndarray of int, shape (N,)
        Series index 0..K-1.
    series_names : tuple of str, length K
        Series labels (the ``series`` column, or R rounded to 0.01 mm).
    spreading_err_mm, velocity_err_m_s, radius_err_mm : ndarray, shape (N,) or None
        One-sigma uncertainties where given.
    rows : tuple of str, length N
        Where each point came from ("line 7" of a CSV, "row 5" of a DataFrame).
    warnings : list of str
        What was dropped or defaulted while reading.
    """

    spreading_mm: np.ndarray
    radius_mm: np.ndarray
    weber: np.ndarray
    velocity_m_s: np.ndarray | None
    series: np.ndarray
    series_names: tuple
    spreading_err_mm: np.ndarray | None = None
    velocity_err_m_s: np.ndarray | None = None
    radius_err_mm: np.ndarray | None = None
    rows: tuple = ()
    source: str | None = None
    warnings: list = field(default_factory=list)
    series_from_radius: bool = False

    @property
    def n_points(self) -> int:
        return int(self.spreading_mm.size)

    @property
    def n_series(self) -> int:
        return len(self.series_names)

    @property
    def has_errors(self) -> bool:
        return any(e is not None for e in (self.spreading_err_mm, self.velocity_err_m_s, self.radius_err_mm))

    @property
    def weber_given(self) -> bool:
        """True when We came from the table, not from U (then U and R errors do not enter We)."""
        return self.velocity_m_s is None

    def series_radius_mm(self) -> np.ndarray:
        """Mean radius of each series, shape (K,), mm."""
        return np.bincount(self.series, self.radius_mm, self.n_series) / np.bincount(self.series, None, self.n_series)


def _list_rows(labels, mask, limit: int = 12) -> str:
    idx = np.flatnonzero(mask)
    shown = [str(labels[i]) for i in idx[:limit]]
    more = f" and {idx.size - limit} more" if idx.size > limit else ""
    return ", ".join(shown) + more


def _numeric(df: pd.DataFrame, col: str, labels, source) -> np.ndarray:
    raw = df[col]
    vals = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    if raw.dtype == object:
        blank = raw.isna().to_numpy() | raw.astype(str).str.strip().isin(["", "nan", "NaN", "NA"]).to_numpy()
    else:
        blank = raw.isna().to_numpy()
    bad = np.isnan(vals) & ~blank
    if bad.any():
        first = raw[bad].iloc[0]
        raise InputError(f"column {col!r} has non-numeric values (e.g. {first!r}) on {_list_rows(labels, bad)}",
                         source)
    if np.isinf(vals).any():
        raise InputError(f"column {col!r} has infinite values on {_list_rows(labels, np.isinf(vals))}", source)
    return vals


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a spreading CSV, every cell as text (checked by :func:`prepare_data`).

    Raises
    ------
    InputError
        The file is missing, empty or not a CSV table.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError("no such file", path)
    try:
        df = pd.read_csv(path, dtype=str, skipinitialspace=True, comment="#")
    except (pd.errors.EmptyDataError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise InputError(f"not a readable CSV table ({str(exc).splitlines()[0]})", path) from exc
    df.columns = [str(c).strip() for c in df.columns]
    if df.empty:
        raise InputError("the table has no data rows", path)
    return df


def prepare_data(df: pd.DataFrame, source: str | None = None, csv_lines: bool = False) -> FitData:
    """Check a spreading table and turn it into arrays.

    Parameters
    ----------
    df : DataFrame
        Columns as contracts.md (see the module docstring).
    source : str, optional
        Name of the input, used in messages.
    csv_lines : bool
        Name rows by their CSV line number (header = line 1) rather than by index.

    Returns
    -------
    FitData

    Raises
    ------
    InputError
        Missing columns, non-numeric/negative values, empty uncertainties,
        nothing left after dropping empty rows.
    """
    if not isinstance(df, pd.DataFrame):
        raise InputError(f"expected a pandas DataFrame, got {type(df).__name__}", source)
    df = df.copy()
    df.columns = [str(c).strip() for c in df.columns]
    if csv_lines:
        labels = np.array([f"line {i + 2}" for i in range(len(df))], dtype=object)
    else:
        labels = np.array([f"row {i}" for i in df.index], dtype=object)
    have = list(df.columns)
    for col in REQUIRED:
        if col not in have:
            raise InputError(f"missing column {col!r} (columns found: {', '.join(have) or 'none'})", source)
    if not any(c in have for c in SPEED_COLUMNS):
        raise InputError(f"missing column 'velocity_m_s' or 'weber' (columns found: {', '.join(have)})", source)
    if len(df) == 0:
        raise InputError("the table has no data rows", source)

    use_velocity = "velocity_m_s" in have
    needed = list(REQUIRED) + (["velocity_m_s"] if use_velocity else ["weber"])
    vals = {c: _numeric(df, c, labels, source) for c in needed}
    has_series = "series" in have
    if has_series:
        ser = df["series"].astype(object).where(df["series"].notna(), None)
        ser = np.array([None if s is None or str(s).strip() == "" else str(s).strip() for s in ser], dtype=object)
    warnings: list[str] = []

    # Rows missing a required value are dropped, with a warning that lists them.
    empty = np.zeros(len(df), bool)
    why = []
    for c in needed:
        m = np.isnan(vals[c])
        if m.any():
            why.append(f"{c} empty on {_list_rows(labels, m)}")
        empty |= m
    if has_series:
        m = np.array([s is None for s in ser])
        if m.any():
            why.append(f"series empty on {_list_rows(labels, m)}")
        empty |= m
    if empty.any():
        warnings.append(f"dropped {int(empty.sum())} row(s) with empty values: {'; '.join(why)}")
    keep = ~empty
    if not keep.any():
        raise InputError("no complete row: every row lacks " + "; ".join(why), source)

    # Positivity.
    for c, strict in (("radius_mm", True), ("spreading_mm", True), ("velocity_m_s", False), ("weber", False)):
        if c in vals:
            v = vals[c]
            bad = keep & ((v <= 0) if strict else (v < 0))
            if bad.any():
                rule = "positive" if strict else "zero or positive"
                raise InputError(f"column {c!r} must be {rule}; bad values on {_list_rows(labels, bad)}", source)

    props = {}
    for c, default in PROPERTY_COLUMNS.items():
        if c in have:
            v = _numeric(df, c, labels, source)
            bad = keep & (v <= 0)
            if bad.any():
                raise InputError(f"column {c!r} must be positive; bad values on {_list_rows(labels, bad)}", source)
            m = keep & np.isnan(v)
            if m.any():
                warnings.append(f"{c} empty on {_list_rows(labels, m)}: used the default {default:g}")
                v = np.where(np.isnan(v), default, v)
            props[c] = v
        else:
            props[c] = np.full(len(df), default)

    errs = {}
    for c in ERROR_COLUMNS:
        if c in have:
            v = _numeric(df, c, labels, source)
            m = keep & np.isnan(v)
            if m.any():
                raise InputError(f"column {c!r} is empty on {_list_rows(labels, m)}; give every row an "
                                 f"uncertainty or remove the column", source)
            bad = keep & (v < 0)
            if bad.any():
                raise InputError(f"column {c!r} must be zero or positive; bad values on {_list_rows(labels, bad)}",
                                 source)
            errs[c] = v[keep]
        else:
            errs[c] = None
    if errs["velocity_err_m_s"] is not None and not use_velocity:
        raise InputError("column 'velocity_err_m_s' needs the column 'velocity_m_s' (the table gives 'weber')", source)

    radius = vals["radius_mm"][keep]
    spreading = vals["spreading_mm"][keep]
    rows = tuple(labels[keep])
    if use_velocity:
        velocity = vals["velocity_m_s"][keep]
        we = weber_number(radius, velocity, props["liquid_density_kg_m3"][keep], props["surface_tension_n_m"][keep])
        if "weber" in have:
            given = _numeric(df, "weber", labels, source)[keep]
            with np.errstate(invalid="ignore", divide="ignore"):
                rel = np.abs(given - we) / np.maximum(we, 1e-300)
            off = np.isfinite(given) & (rel > WEBER_MISMATCH)
            if off.any():
                warnings.append(f"column 'weber' differs by more than {WEBER_MISMATCH:.0%} from rho U^2 R / gamma on "
                                f"{_list_rows(np.array(rows, dtype=object), off)}; used the value computed from "
                                f"velocity_m_s")
    else:
        velocity = None
        we = vals["weber"][keep]
        for c in PROPERTY_COLUMNS:
            if c in have:
                warnings.append(f"column {c!r} is not used: the table gives 'weber' directly")

    if has_series:
        names_per_row = ser[keep]
    else:
        names_per_row = np.array([f"{r:.2f}" for r in np.round(radius, 2)], dtype=object)
    # Series ordered by mean radius (then name), so the output reads small to large drops.
    uniq = sorted(set(names_per_row))
    mean_r = {u: float(np.mean(radius[names_per_row == u])) for u in uniq}
    names = tuple(sorted(uniq, key=lambda u: (mean_r[u], u)))
    index = {u: i for i, u in enumerate(names)}
    series = np.array([index[u] for u in names_per_row], dtype=int)

    return FitData(spreading_mm=spreading, radius_mm=radius, weber=we, velocity_m_s=velocity, series=series,
                   series_names=names, spreading_err_mm=errs["spreading_err_mm"],
                   velocity_err_m_s=errs["velocity_err_m_s"], radius_err_mm=errs["radius_err_mm"], rows=rows,
                   source=source, warnings=warnings, series_from_radius=not has_series)


def check_fittable(data: FitData, n_params: int, free_exponent: bool) -> None:
    """Refuse tables that cannot determine the model's parameters.

    Raises
    ------
    InputError
        A series with a single point, fewer points than parameters + 1, or
        no variation of ``2 R We^n`` within any series.
    """
    counts = np.bincount(data.series, minlength=data.n_series)
    single = np.flatnonzero(counts == 1)
    if single.size:
        parts = []
        for k in single:
            i = int(np.flatnonzero(data.series == k)[0])
            parts.append(f"series {data.series_names[k]!r} ({data.rows[i]})")
        hint = (" (series are radius_mm rounded to 0.01 mm; add a 'series' column to group drops of one size)"
                if data.series_from_radius else "")
        raise InputError("a series with a single point cannot give its Delta0: " + ", ".join(parts)
                         + "; add points or remove it" + hint, data.source)
    if data.n_points <= n_params:
        what = f"{data.n_series} Delta0 + prefactor" + (" + exponent" if free_exponent else "")
        raise InputError(f"{data.n_points} points for {n_params} parameters ({what}); need at least "
                         f"{n_params + 1} points", data.source)
    # a is only identified if We varies within some series (a radius jitter alone is no lever arm).
    we = data.weber
    spread = [np.ptp(we[data.series == k]) for k in range(data.n_series)]
    if max(spread) <= 1e-9 * max(np.abs(we).max(), 1e-300):
        raise InputError(f"the Weber number is the same for every point of each series (We = "
                         f"{', '.join(f'{w:.4g}' for w in np.unique(np.round(we, 9))[:6])}), so the prefactor cannot "
                         f"be separated from Delta0; vary the impact speed within a series", data.source)
    if free_exponent:
        distinct = len(np.unique(np.round(data.weber[data.weber > 0], 10)))
        if distinct < 3:
            raise InputError(f"a free exponent needs at least 3 distinct positive Weber numbers, the table has "
                             f"{distinct}", data.source)
