"""The pyramid builder: one source, one options object, one atomically published folder."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

import pyvips
import rasterio

from ..build import PENDING, atomic_dir, atomic_file, pending_marker, sweep
from ..errors import DiskSpaceError, InputError, RovermapError
from ..raster import open_raster
from .plan import GDAL_CACHE_MB, PyramidOptions, _check_disk, _disk_free, _estimate_bytes, _plan
from .stream import _build_into, _could_be_direct, _vips_error

__all__ = ["build_pyramid"]

_DEFAULTS = PyramidOptions()


def build_pyramid(src: Path, dest: Path, options: PyramidOptions = _DEFAULTS) -> dict[str, Any]:
    """Cut ``src`` into a tile pyramid in the folder ``dest``; return its pyramid.json dict.

    ``options`` (:class:`PyramidOptions`) says how: tile size and format, the site frame to
    place the image in (an image in another CRS is reprojected into it), a hand placement
    (``pixel_size``/``origin``, required without georeferencing), DEM rendering and the kept
    float copy, a disk-space check and a progress callback.

    Atomic (:func:`rovermap.build.atomic_dir`): built in a temporary sibling of ``dest``,
    pyramid.json written last, renamed into place; on error, Ctrl-C or SIGTERM the temporary is
    removed and ``dest`` is untouched; temporaries of killed builds next to ``dest`` are swept
    first.  With ``options.pending`` the folder also holds a :data:`rovermap.build.PENDING`
    marker when it appears: the caller registers the build, then calls
    :func:`rovermap.build.settle`.  Not enough free disk for the estimate raises
    :class:`DiskSpaceError` before anything is written.
    """
    src, dest, o = Path(src), Path(dest), options
    with contextlib.ExitStack() as stack:
        # bounded GDAL block cache (its default is 5% of RAM); threaded JPEG 2000 decoding
        stack.enter_context(rasterio.Env(GDAL_CACHEMAX=GDAL_CACHE_MB, GDAL_NUM_THREADS="ALL_CPUS"))
        ds = stack.enter_context(open_raster(src))
        plan = _plan(ds, src, o.site, o.pixel_size, o.origin, stack)
        if o.kind == "dem" and len(plan.colour) != 1:
            raise InputError(f"{src}: a DEM must have one band of heights, it has {ds.count}")
        if plan.width * plan.height == 0:
            raise InputError(f"{src}: the image is empty ({plan.width} x {plan.height})")
        direct = o.kind == "image" and _could_be_direct(plan)
        need = _estimate_bytes(plan, o.fmt, o.tile_size, o.kind, direct, o.dem_copy is not None)
        dest.parent.mkdir(parents=True, exist_ok=True)
        _check_disk(src, dest.parent, need, o.disk_free or _disk_free)
        sweep(dest.parent)
        inside = o.dem_copy is not None and Path(o.dem_copy).parent == dest
        if o.dem_copy is not None and not inside:
            o.dem_copy.parent.mkdir(parents=True, exist_ok=True)
            sweep(o.dem_copy.parent)
        try:
            with atomic_dir(dest) as tmp, \
                    (atomic_file(o.dem_copy) if o.dem_copy is not None and not inside
                     else contextlib.nullcontext(None)) as dem_out:
                dem_tmp = tmp / o.dem_copy.name if inside and o.dem_copy is not None \
                    else dem_out
                info = _build_into(src, tmp, plan, o, dem_tmp)
                if o.kind == "dem":
                    ref = o.dem_ref or (o.dem_copy.name if o.dem_copy is not None else None)
                    info["dem"] = {"file": ref if o.dem_copy is not None else None,
                                   **info.pop("_dem"), "style": o.dem_style}
                if o.build is not None:
                    info["build"] = o.build
                info.update(o.overrides or {})
                (tmp / "pyramid.json").write_text(json.dumps(info, indent=1))
                if o.pending is not None:
                    (tmp / PENDING).write_text(json.dumps(pending_marker(o.pending)))
        except pyvips.Error as exc:
            raise _vips_error(src, exc) from exc
        except OSError as exc:
            if not isinstance(exc, RovermapError) and exc.errno == 28:
                raise DiskSpaceError(f"{src}: the disk filled up while building {dest}; "
                                     "nothing was left behind") from exc
            raise
    return info
