"""ParaView export: one VTK UnstructuredGrid (.vtu) per field snapshot and a .pvd time index.

Material points are written as VTK_VERTEX cells carrying the snapshot fields as point data.
The XML is written directly (ASCII data arrays), so no VTK library is needed.
"""
from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import xarray as xr

from .errors import ResultFileError
from .io import read_result

_VTK_VERTEX = 1
_VTK_TYPES = {"f": "Float64", "i1": "Int8", "u1": "UInt8", "i4": "Int32", "i8": "Int64", "u4": "UInt32"}


def _vtk_type(values: np.ndarray) -> tuple[str, np.ndarray]:
    kind = values.dtype.kind
    if kind == "f":
        return "Float64", values.astype(np.float64)
    if kind == "b":
        return "UInt8", values.astype(np.uint8)
    if kind in "iu":
        key = f"{kind}{values.dtype.itemsize}"
        if key in _VTK_TYPES:
            return _VTK_TYPES[key], values
        return "Int64", values.astype(np.int64)
    raise ValueError(f"cannot write a {values.dtype} array to VTK")


def _ascii(values: np.ndarray) -> str:
    flat = np.asarray(values).reshape(-1)
    if flat.dtype.kind == "f":
        # repr precision: the file shows exactly the numbers in the result
        return " ".join(np.char.mod("%.17g", flat).tolist())
    return " ".join(map(str, flat.tolist()))


def _data_array(name: str, values: np.ndarray, components: int) -> str:
    vtk_type, values = _vtk_type(np.asarray(values))
    return (f'        <DataArray type="{vtk_type}" Name={quoteattr(name)} NumberOfComponents="{components}" '
            f'format="ascii">\n{_ascii(values)}\n        </DataArray>\n')


def _coordinates(ds: xr.Dataset, i: int) -> np.ndarray:
    if "position" in ds:
        return ds["position"].isel(snapshot_time=i).transpose("point", "xyz").values
    if "point_x0" in ds:
        x0 = ds["point_x0"].transpose("point", "xyz").values
        if "displacement" in ds:
            return x0 + ds["displacement"].isel(snapshot_time=i).transpose("point", "xyz").values
        return x0
    raise ResultFileError("the result has neither a `position` snapshot field nor the static `point_x0`: "
                          "no coordinates to export")


def _snapshot_fields(ds: xr.Dataset) -> list[str]:
    return [str(n) for n, v in ds.data_vars.items()
            if v.dims and v.dims[0] == "snapshot_time" and "point" in v.dims]


def _write_vtu(path: Path, x: np.ndarray, fields: dict[str, tuple[np.ndarray, int]]) -> None:
    n = len(x)
    parts = ['<?xml version="1.0"?>\n',
             '<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" header_type="UInt64">\n',
             '  <UnstructuredGrid>\n',
             f'    <Piece NumberOfPoints="{n}" NumberOfCells="{n}">\n',
             '      <PointData>\n']
    for name, (values, components) in fields.items():
        parts.append(_data_array(name, values, components))
    parts += ['      </PointData>\n', '      <Points>\n',
              _data_array("Points", x.astype(np.float64), 3),
              '      </Points>\n', '      <Cells>\n',
              _data_array("connectivity", np.arange(n, dtype=np.int64), 1),
              _data_array("offsets", np.arange(1, n + 1, dtype=np.int64), 1),
              _data_array("types", np.full(n, _VTK_VERTEX, dtype=np.uint8), 1),
              '      </Cells>\n', '    </Piece>\n', '  </UnstructuredGrid>\n', '</VTKFile>\n']
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(parts), encoding="ascii")
    os.replace(tmp, path)


def export_vtk(result_path: str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    """Write <out_dir>/<stem>_<i>.vtu for every snapshot and <out_dir>/<stem>.pvd; returns all paths.

    Coordinates: the `position` snapshot field if stored, else the static `point_x0` (point, xyz)
    plus `displacement` if stored, else `point_x0`. Raises ResultFileError when the file has no
    snapshots or no way to place the points.
    """
    result_path = Path(result_path)
    ds = read_result(result_path)
    if "snapshot_time" not in ds.dims or ds.sizes["snapshot_time"] == 0:
        raise ResultFileError(f"result file {str(result_path)!r} has no field snapshots to export "
                              f"(run the scene with output.snapshots > 0)", path=str(result_path))
    names = _snapshot_fields(ds)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = result_path.stem
    written: list[Path] = []
    times = ds["snapshot_time"].values
    for i in range(len(times)):
        try:
            x = _coordinates(ds, i)
        except ResultFileError as exc:
            raise ResultFileError(f"result file {str(result_path)!r}: {exc}", path=str(result_path)) from None
        fields = {}
        for name in names:
            var = ds[name].isel(snapshot_time=i)
            other = [d for d in var.dims if d != "point"]
            values = var.transpose("point", *other).values
            components = int(np.prod([var.sizes[d] for d in other])) if other else 1
            fields[name] = (values.reshape(len(x), components), components)
        path = out_dir / f"{stem}_{i:04d}.vtu"
        _write_vtu(path, x, fields)
        written.append(path)
    pvd = out_dir / f"{stem}.pvd"
    lines = ['<?xml version="1.0"?>\n', '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n',
             '  <Collection>\n']
    for t, path in zip(times, written):
        lines.append(f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(path.name)}/>\n')
    lines += ['  </Collection>\n', '</VTKFile>\n']
    pvd.write_text("".join(lines), encoding="ascii")
    written.append(pvd)
    return written
