"""ParaView export: an XDMF 3 file beside results.h5 that references its particle snapshots.

The XDMF (``results.xdmf``) holds no numbers, only the paths of the HDF5 datasets: a temporal
collection with one grid per snapshot, each a Polyvertex cloud of the fluid particles with

    Geometry  XY          snapshots/<k>/position  (Nf, 2) m, tank frame
    Attribute velocity    snapshots/<k>/velocity  (Nf, 2) m/s, tank frame   (Vector, node)
    Attribute density     snapshots/<k>/density   (Nf,)   kg/m^3            (Scalar, node)
    Attribute pressure    snapshots/<k>/pressure  (Nf,)   Pa                (Scalar, node)
    Topology  Polyvertex  xdmf/vertices           (Nf, 1) particle indices

and its ``Time`` (s). A run rewrites it after every snapshot, atomically (a temporary file
renamed over the old one), so a running or crashed run's XDMF opens in ParaView
(File > Open > results.xdmf, reader "Xdmf3ReaderT") with every snapshot written so far.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py

__all__ = ["write_xdmf", "FIELDS"]

# name -> (AttributeType, components); position is the geometry.
FIELDS = {"velocity": ("Vector", 2), "density": ("Scalar", 1), "pressure": ("Scalar", 1)}
_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}


def _data_item(parent, h5name: str, ds) -> None:
    item = ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, ds.shape)),
                         NumberType=_TYPES[ds.dtype.kind], Precision=str(ds.dtype.itemsize),
                         Format="HDF")
    item.text = f"{h5name}:{ds.name}"


def xdmf_tree(f: h5py.File, h5name: str) -> ET.ElementTree:
    """The XDMF document for the open results file ``f`` (referenced as ``h5name``)."""
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    series = ET.SubElement(domain, "Grid", Name="fluid", GridType="Collection",
                           CollectionType="Temporal")
    snaps = f["snapshots"]
    vertices = f.get("xdmf/vertices")
    for name in sorted(snaps):
        g = snaps[name]
        if "position" not in g or vertices is None:
            continue
        n = g["position"].shape[0]
        grid = ET.SubElement(series, "Grid", Name=f"snapshot {name}", GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(g.attrs["time"])))
        topo = ET.SubElement(grid, "Topology", TopologyType="Polyvertex",
                             NumberOfElements=str(n), NodesPerElement="1")
        _data_item(topo, h5name, vertices)
        geom = ET.SubElement(grid, "Geometry", GeometryType="XY")
        _data_item(geom, h5name, g["position"])
        for field, (kind, _) in FIELDS.items():
            if field in g:
                att = ET.SubElement(grid, "Attribute", Name=field, AttributeType=kind,
                                    Center="Node")
                _data_item(att, h5name, g[field])
    ET.indent(root)
    return ET.ElementTree(root)


def write_xdmf(results: str | Path | h5py.File, out: str | Path | None = None) -> Path:
    """Write (atomically) the XDMF of a results.h5 (a path, a run folder, or the open file of
    a run in progress); default ``results.xdmf`` beside it. Returns its path."""
    if isinstance(results, h5py.File):
        h5path = Path(results.filename)
        tree = xdmf_tree(results, h5path.name)
    else:
        h5path = Path(results)
        if h5path.is_dir():
            h5path = h5path / "results.h5"
        with h5py.File(h5path, "r", locking=False) as f:
            if "cases" in f:
                raise ValueError(f"{h5path}: a sweep; its snapshots are per case "
                                 "(snapshots/<k>/<case>/): run the case alone for ParaView")
            tree = xdmf_tree(f, h5path.name)
    out = Path(out) if out is not None else h5path.with_suffix(".xdmf")
    tmp = out.with_name(out.name + ".tmp")
    tree.write(tmp, xml_declaration=True, encoding="utf-8")
    os.replace(tmp, out)
    return out
