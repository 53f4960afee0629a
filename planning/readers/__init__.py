"""Input readers: drawing bytes in, contours (closed) and strokes (open) in mm out.

- :mod:`.options` -- :class:`DrawingOptions`: raster mode, chord tolerance, DXF layers, scale, limits.
- :mod:`.flatten` -- curves (Béziers, elliptic arcs) to polylines within a chord tolerance.
- :mod:`.xml_guard` -- the safety pass over SVG bytes before any parser sees them.
- :mod:`.svg` -- SVG through svgelements; :mod:`.dxf` -- DXF through ezdxf.
- :mod:`.vector` -- document paths -> placed, validated contours and their report.
- :mod:`.dispatch` -- which reader a picture needs (PNG/JPEG, SVG, DXF) and the raster modes.
"""
