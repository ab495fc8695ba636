"""Read a .vtu or .vtp file with VTK's own XML reader and print what VTK
saw as one JSON object: point and cell counts, every point- and cell-data
array with its tuple and component counts, the points of each cell, the
coordinates, and every error or warning the reader raised.

Exit 3 when the vtk module is missing (the Rust test then skips).
"""

import json
import sys

try:
    import vtk
    from vtk.util.numpy_support import vtk_to_numpy
except ImportError as e:  # pragma: no cover
    print(f"python vtk is missing: {e}", file=sys.stderr)
    sys.exit(3)

path = sys.argv[1]
if path.endswith(".vtu"):
    reader = vtk.vtkXMLUnstructuredGridReader()
elif path.endswith(".vtp"):
    reader = vtk.vtkXMLPolyDataReader()
else:
    sys.exit(f"{path}: expected .vtu or .vtp")

messages = []


@vtk.calldata_type(vtk.VTK_STRING)
def record(obj, event, text=None):
    messages.append(f"{event} from {obj.GetClassName()}: {(text or '').strip()}")


# Errors also go to the output window: capture them as text.
output = vtk.vtkStringOutputWindow()
vtk.vtkOutputWindow.SetInstance(output)
reader.AddObserver("ErrorEvent", record)
reader.AddObserver("WarningEvent", record)
reader.SetFileName(path)
reader.Update()
data = reader.GetOutput()
text = output.GetOutput()
if text.strip():
    messages.append(text.strip())


def arrays(attributes):
    out = {}
    for k in range(attributes.GetNumberOfArrays()):
        a = attributes.GetArray(k)
        out[a.GetName()] = {
            "tuples": a.GetNumberOfTuples(),
            "components": a.GetNumberOfComponents(),
            "values": vtk_to_numpy(a).ravel().tolist(),
        }
    return out


cells = []
ids = vtk.vtkIdList()
for c in range(data.GetNumberOfCells()):
    data.GetCellPoints(c, ids)
    cells.append([ids.GetId(k) for k in range(ids.GetNumberOfIds())])
points = data.GetPoints()
coords = vtk_to_numpy(points.GetData()).ravel().tolist() if points else []

print(
    json.dumps(
        {
            "vtk_version": vtk.vtkVersion.GetVTKVersion(),
            "points": data.GetNumberOfPoints(),
            "cells": data.GetNumberOfCells(),
            "cell_types": sorted({data.GetCellType(c) for c in range(data.GetNumberOfCells())}),
            "cell_points": cells,
            "coordinates": coords,
            "point_data": arrays(data.GetPointData()),
            "cell_data": arrays(data.GetCellData()),
            "messages": messages,
        }
    )
)
