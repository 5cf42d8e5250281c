"""Check XDMF files written by drumseg: well-formed XML, and every HDF DataItem
names an existing dataset whose shape matches the DataItem's Dimensions, on a
one-cell-thick 3DCoRectMesh whose cell count matches the attributes."""
import os
import sys
import xml.etree.ElementTree as ET

import h5py


def check(path):
    root = ET.parse(path).getroot()
    base = os.path.dirname(path)
    grids = [g for g in root.iter("Grid") if g.get("GridType") == "Uniform"]
    assert grids, f"{path}: no uniform grid"
    for g in grids:
        topo = g.find("Topology")
        assert topo.get("TopologyType") == "3DCoRectMesh"
        nodes = [int(v) for v in topo.get("Dimensions").split()]
        assert nodes[0] == 2, "one cell thick in Z"
        cells = [n - 1 for n in nodes]  # [1, nz, nx]
        for attr in g.findall("Attribute"):
            item = attr.find("DataItem")
            dims = [int(v) for v in item.get("Dimensions").split()]
            assert dims[:3] == cells, f"{attr.get('Name')}: {dims} vs cells {cells}"
            fname, dset = item.text.strip().split(":")
            with h5py.File(os.path.join(base, fname), "r") as f:
                assert dset in f, f"{dset} missing in {fname}"
                # The datasets are stored [nz][nx](...) without the unit Z axis.
                assert list(f[dset].shape) == dims[1:], f"{dset}: {f[dset].shape} vs {dims}"
    return len(grids)


if __name__ == "__main__":
    for p in sys.argv[1:]:
        n = check(p)
        print(f"{p}: {n} grid(s) OK")
