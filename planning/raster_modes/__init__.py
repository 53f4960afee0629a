"""Raster modes beyond the outline (:func:`planning.contours.contours_from_picture`):

- :mod:`.centerline` -- the ink's skeleton walked into strokes (a pen line drawn once);
- :mod:`.fill` -- parallel hatch lines inside the ink joined into few strokes (spray, polish).

Both take the binary ink mask of :func:`planning.picture.binarise` and a placement, and return
contours in mm on the plane with the same report as the outline mode.
"""
