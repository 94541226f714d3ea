"""The point clouds of `workbench map --input …`: many files as one cloud, and their CRS.

`expand_inputs` turns the repeated `--input` values (files, directories, globs) into the list of
cloud files; `read_clouds` reads them into one cloud (the fields every file has, concatenated in
the order given) with the CRS they share. A LAS/LAZ carries its CRS (WKT or GeoTIFF keys):
coordinates in feet are converted to metres (the CRS kept, its axes in metres, so the exports
land where the file does); geographic degrees are projected to the local UTM zone with pyproj.
"""

from __future__ import annotations

import glob
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import InputError

__all__ = ["CloudInput", "expand_inputs", "las_crs", "metric_crs", "read_clouds"]

#: the unit factor (m per unit) above which a CRS is taken as metres
_METRE_TOLERANCE = 1e-9


def expand_inputs(values: list[str]) -> list[Path]:
    """The cloud files named by `--input` values: a file, a directory (its cloud files, sorted)
    or a glob pattern (its matches, sorted); each file once, in the order given.

    Raises InputError naming the value when a directory or a pattern holds no cloud file."""
    from workbench.io.cloud_readers import CLOUD_SUFFIXES, is_cloud_path

    out: list[Path] = []
    for value in values:
        path = Path(value)
        if path.is_dir():
            found = sorted(
                p for p in path.iterdir() if p.is_file() and p.suffix.lower() in CLOUD_SUFFIXES
            )
            if not found:
                msg = (
                    f"--input {value}: a directory with no point cloud ({' '.join(CLOUD_SUFFIXES)})"
                )
                raise InputError(msg)
        elif glob.has_magic(value) and not path.exists():
            found = sorted(Path(p) for p in glob.glob(value) if is_cloud_path(p))
            if not found:
                msg = f"--input {value}: the pattern matches no point cloud file"
                raise InputError(msg)
        else:
            found = [path]
        out.extend(p for p in found if p not in out)
    return out


@dataclass
class CloudInput:
    """One cloud read from one or more files.

    fields : {name: (n,) array} — x, y, z float64 metres (converted, projected) and the fields
        every file has. crs : str or None — the CRS of x, y ("EPSG:n" or WKT), in metres.
    notes : lines for the user (a conversion, a projection, a field only some files have).
    """

    fields: dict[str, np.ndarray]
    crs: str | None = None
    paths: list[Path] = field(default_factory=list)
    points_per_file: list[int] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def las_crs(path: Path) -> Any:
    """The pyproj CRS of a LAS/LAZ file (its WKT or GeoTIFF-keys VLR), or None."""
    import laspy

    try:
        with laspy.open(str(path)) as reader:
            return reader.header.parse_crs()
    except Exception:  # laspy or pyproj on a VLR they cannot parse: the file has no usable CRS
        return None


#: GeoTIFF keys of the LAS GeoKeyDirectory VLR that give the units of the coordinates
_PROJ_LINEAR_UNITS, _VERTICAL_UNITS = 3076, 4099
_WKT_RECORD = 2112
#: EPSG units of length a GeoTIFF key may name: (name, metres per unit)
_GEOKEY_UNITS = {
    9001: ("metre", 1.0),
    9002: ("foot", 0.3048),
    9003: ("US survey foot", 1200.0 / 3937.0),
    9005: ("Clarke's foot", 0.3047972654),
    9036: ("kilometre", 1000.0),
}


def geokey_units(path: Path) -> dict[int, tuple[str, float]]:
    """{GeoTIFF key: (unit name, m per unit)} of the units a LAS/LAZ's GeoTIFF keys state
    (ProjLinearUnits 3076, VerticalUnits 4099), when its CRS comes from those keys (no WKT
    VLR). libgeotiff and PDAL let ProjLinearUnits override the units of the EPSG code
    (PDAL's `mvk-thin.las`: EPSG:26995, metres, with its coordinates in US feet); laspy's
    `parse_crs` does not."""
    import laspy

    try:
        with laspy.open(str(path)) as reader:
            vlrs = list(reader.header.vlrs)
    except Exception:  # an unreadable header has no units to give (the reader says why)
        return {}
    if any(getattr(v, "record_id", None) == _WKT_RECORD for v in vlrs):
        return {}
    for vlr in vlrs:
        keys = getattr(vlr, "geo_keys", None)
        if keys:
            found = {k.id: k.value_offset for k in keys if k.tiff_tag_location == 0}
            return {
                key: _GEOKEY_UNITS[found[key]]
                for key in (_PROJ_LINEAR_UNITS, _VERTICAL_UNITS)
                if found.get(key) in _GEOKEY_UNITS
            }
    return {}


def metric_crs(crs: Any, source: str | Path) -> tuple[Any, float, float, str | None]:
    """(the CRS with its axes in metres, m per horizontal unit, m per vertical unit, a note).

    A projected CRS in feet becomes the same projection in metres (so a map in metres is in it);
    a geographic CRS is refused here (`read_clouds` projects it first)."""
    from pyproj import CRS

    horizontal, vertical = crs, None
    if crs.is_compound:
        subs = crs.sub_crs_list
        horizontal = subs[0]
        vertical = subs[1] if len(subs) > 1 else None
    axis = horizontal.axis_info[0]
    factor = float(axis.unit_conversion_factor or 1.0)
    v_factor = factor
    if vertical is not None and vertical.axis_info:
        v_factor = float(vertical.axis_info[0].unit_conversion_factor or 1.0)
    if horizontal.is_geographic:
        msg = f"{source}: the CRS {horizontal.name!r} is geographic (degrees), not metres"
        raise InputError(msg)
    if abs(factor - 1.0) <= _METRE_TOLERANCE:
        return horizontal, 1.0, v_factor, None
    d = horizontal.to_json_dict()
    for ax in d.get("coordinate_system", {}).get("axis", []):
        ax["unit"] = "metre"
    d.pop("id", None)
    d["name"] = f"{d.get('name', 'CRS')} (metres)"
    note = (
        f"{source}: coordinates in {axis.unit_name} ({factor:.10g} m) converted to metres "
        f"(CRS {horizontal.name})"
    )
    return CRS.from_json_dict(d), factor, v_factor, note


def _crs_text(crs: Any) -> str:
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.to_wkt()


def _to_utm(fields: dict[str, np.ndarray], crs: Any, source: Path) -> tuple[Any, str]:
    """Project a geographic cloud (degrees) to the UTM zone of its centre (pyproj)."""
    from pyproj import CRS, Transformer

    lon, lat = np.asarray(fields["x"]), np.asarray(fields["y"])
    ok = np.isfinite(lon) & np.isfinite(lat)
    for name, values, low, high in (("x", lon, -180.0, 360.0), ("y", lat, -90.0, 90.0)):
        bad = ok & ((values < low) | (values > high))
        if bad.any():
            worst = float(values[bad][np.argmax(np.abs(values[bad]))])
            msg = (
                f"{source}: field {name!r}: the CRS {crs.name!r} is geographic but "
                f"{int(bad.sum())} of {lon.size} points are not degrees ({name} = {worst:g}, "
                f"outside {low:g} … {high:g}); reproject the file to a projected CRS in metres"
            )
            raise InputError(msg)
    lon0, lat0 = float(np.median(lon[ok])), float(np.median(lat[ok]))
    zone = int((((lon0 + 180) % 360) // 6) + 1)
    utm = CRS.from_epsg((32600 if lat0 >= 0 else 32700) + zone)
    to_utm = Transformer.from_crs(crs, utm, always_xy=True)
    x, y = (np.asarray(a, np.float64) for a in to_utm.transform(lon, lat))
    lost = ok & ~(np.isfinite(x) & np.isfinite(y))
    if lost.any():  # pyproj gives inf where the projection does not reach
        msg = (
            f"{source}: field 'x': {int(lost.sum())} of {lon.size} points cannot be projected "
            f"from {crs.name} to {utm.name} (too far from its zone); reproject the file to a "
            "projected CRS in metres"
        )
        raise InputError(msg)
    fields["x"], fields["y"] = x, y
    note = f"{source}: geographic {crs.name} (degrees) projected to {utm.name} ({_crs_text(utm)})"
    return utm, note


def _read_one(path: Path) -> tuple[dict[str, np.ndarray], str | None, list[str]]:
    from workbench.io.cloud_readers import read_cloud

    fields = read_cloud(path)
    notes: list[str] = []
    crs = las_crs(path) if path.suffix.lower() in (".las", ".laz") else None
    if crs is None or not np.isfinite(np.asarray(fields["x"])).any():  # no point: nothing to move
        return fields, None, notes
    horizontal = crs.sub_crs_list[0] if crs.is_compound else crs
    if horizontal.is_geographic:
        horizontal, note = _to_utm(fields, horizontal, path)
        notes.append(note)
        crs = horizontal
    metric, factor, v_factor, note = metric_crs(crs, path)
    if note:
        notes.append(note)
    units = geokey_units(path)
    if _PROJ_LINEAR_UNITS in units and abs(units[_PROJ_LINEAR_UNITS][1] - factor) > 1e-9:
        name, factor = units[_PROJ_LINEAR_UNITS]
        v_factor = factor
        notes.append(
            f"{path}: coordinates in {name} ({factor:.10g} m) by the GeoTIFF key "
            f"ProjLinearUnits (not the units of {horizontal.name}), converted to metres"
        )
    if _VERTICAL_UNITS in units:
        v_factor = units[_VERTICAL_UNITS][1]
    if factor != 1.0:
        fields["x"] = fields["x"] * factor
        fields["y"] = fields["y"] * factor
    if v_factor != 1.0:
        fields["z"] = fields["z"] * v_factor
    return fields, _crs_text(metric), notes


def read_clouds(paths: list[Path]) -> CloudInput:
    """The files as one cloud (see the module text); an error naming the files when their CRS
    differ."""
    if not paths:
        msg = "--input: no point cloud given"
        raise InputError(msg)
    parts: list[dict[str, np.ndarray]] = []
    crss: list[str | None] = []
    notes: list[str] = []
    for path in paths:
        fields, crs, more = _read_one(path)
        parts.append(fields)
        crss.append(crs)
        notes.extend(more)
    if len(set(crss)) > 1:
        from pyproj import CRS

        same = {CRS.from_user_input(c).to_wkt() if c else None for c in crss}
        if len(same) > 1:
            listing = "; ".join(
                f"{p.name}: {c or 'none'}" for p, c in zip(paths, crss, strict=True)
            )
            msg = f"--input: the clouds are in different CRS ({listing}); reproject them to one"
            raise InputError(msg)
    common = [k for k in parts[0] if all(k in p for p in parts[1:])]
    dropped = sorted({k for p in parts for k in p} - set(common))
    if dropped:
        notes.append(f"fields not in every file, left out: {', '.join(dropped)}")
    if len(parts) == 1:
        fields = parts[0]
    else:
        fields = {}
        for k in common:
            cols = [np.asarray(p[k]).reshape(-1) for p in parts]
            fields[k] = np.concatenate(cols)
    return CloudInput(
        fields=fields,
        crs=crss[0],
        paths=list(paths),
        points_per_file=[int(np.asarray(p["x"]).size) for p in parts],
        notes=notes,
    )
