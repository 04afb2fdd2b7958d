"""Read a VTU with meshio (as a real client would) and print what it saw as JSON.

Used by tests/meshio_roundtrip.rs. Usage: python3 meshio_read.py FILE.vtu
"""
import json
import sys

import meshio

m = meshio.read(sys.argv[1])
out = {
    "points": m.points.tolist(),
    "cells": [[block.type, block.data.tolist()] for block in m.cells],
    "cell_data": {
        name: [arr.reshape(len(arr), -1).tolist() for arr in arrays]
        for name, arrays in m.cell_data.items()
    },
    "field_data": {name: arr.reshape(-1).tolist() for name, arr in m.field_data.items()},
}
json.dump(out, sys.stdout)
