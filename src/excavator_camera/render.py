"""Renderers of a :class:`~excavator_camera.view.Frame` into an RGB image, and its JPEG.

``raster`` (the default): Pillow's polygon and line rasterizer (C code, no GPU), about 2-5 ms a
320 x 240 frame here. ``vtk``: the same polygons through VTK's offscreen OpenGL (EGL with Mesa's
llvmpipe where there is no GPU), if VTK is installed: a real 3D pipeline, measured side by side
in ``bench/camera.py``; it costs several times the raster's CPU a frame. JPEG by libjpeg-turbo
through ``simplejpeg``.
"""

from __future__ import annotations

import os
from typing import Any, Protocol

import numpy as np

from excavator_camera.view import SKY, CameraSettings, Frame

MAX_JPEG_BYTES = 1 << 21          # the largest frame a receiver accepts (a 1920 x 1080 at quality 100 is below)


class RendererError(RuntimeError):
    """A renderer cannot start here; the text names it and what to do."""


class Renderer(Protocol):
    def draw(self, frame: Frame) -> np.ndarray:
        """The frame as an H x W x 3 uint8 RGB image."""
        ...


class RasterRenderer:
    """Pillow's ImageDraw over the frame's polygons (sky, ground, cut soil, grid, solids)."""

    def __init__(self, settings: CameraSettings) -> None:
        try:
            from PIL import Image, ImageDraw
        except ImportError as exc:       # pragma: no cover - a dependency of the project
            raise RendererError(f"camera renderer 'raster' cannot start: {exc} (pip install pillow)") from exc
        self._image_module, self._draw_module = Image, ImageDraw
        self.size = (settings.width_px, settings.height_px)

    def draw(self, frame: Frame) -> np.ndarray:
        image = self._image_module.new("RGB", self.size, SKY)
        draw = self._draw_module.Draw(image)
        for polygon in frame.ground:
            draw.polygon([tuple(p) for p in polygon.points.tolist()], fill=polygon.colour)
        for points, colour in frame.lines:
            draw.line([tuple(p) for p in points.tolist()], fill=colour, width=1)
        for polygon in frame.solids:
            draw.polygon([tuple(p) for p in polygon.points.tolist()], fill=polygon.colour)
        return np.asarray(image)


class VtkRenderer:
    """The frame's polygons in VTK's offscreen render window (OpenGL, through EGL where there is no
    display): three 2D layers drawn in order, the ground, the lines on it, the solids."""

    def __init__(self, settings: CameraSettings) -> None:
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")   # no X server needed
        try:
            import vtk
            from vtk.util.numpy_support import vtk_to_numpy
        except ImportError as exc:
            raise RendererError(f"camera renderer 'vtk' cannot start: {exc} (pip install vtk, or renderer: raster)") \
                from exc
        self._vtk, self._to_numpy = vtk, vtk_to_numpy
        self.size = (settings.width_px, settings.height_px)
        self._window = vtk.vtkRenderWindow()
        self._window.SetOffScreenRendering(1)
        self._window.SetSize(*self.size)
        renderer = vtk.vtkRenderer()
        renderer.SetBackground(*(c / 255.0 for c in SKY))
        self._window.AddRenderer(renderer)
        self._layers = []
        for _ in range(3):
            polys = vtk.vtkPolyData()
            mapper = vtk.vtkPolyDataMapper2D()
            mapper.SetInputData(polys)
            actor = vtk.vtkActor2D()
            actor.SetMapper(mapper)
            renderer.AddViewProp(actor)
            self._layers.append(polys)
        self._grab = vtk.vtkWindowToImageFilter()
        self._grab.SetInput(self._window)
        self._grab.ReadFrontBufferOff()
        try:
            self._window.Render()
        except Exception as exc:  # whatever the OpenGL stack raises
            raise RendererError(f"camera renderer 'vtk' cannot render offscreen: {exc}") from exc

    def _layer(self, polys: Any, shapes: Any, lines: bool) -> None:
        vtk = self._vtk
        points, cells, colours = vtk.vtkPoints(), vtk.vtkCellArray(), vtk.vtkUnsignedCharArray()
        colours.SetNumberOfComponents(3)
        height = self.size[1]
        for vertices, colour in shapes:
            ids = [points.InsertNextPoint(float(u), float(height - v), 0.0) for u, v in vertices]
            cells.InsertNextCell(len(ids), ids)
            colours.InsertNextTuple3(*colour)
        polys.SetPoints(points)
        if lines:
            polys.SetLines(cells)
        else:
            polys.SetPolys(cells)
        polys.GetCellData().SetScalars(colours)

    def draw(self, frame: Frame) -> np.ndarray:
        ground, lines, solids = self._layers
        self._layer(ground, [(p.points, p.colour) for p in frame.ground], lines=False)
        self._layer(lines, frame.lines, lines=True)
        self._layer(solids, [(p.points, p.colour) for p in frame.solids], lines=False)
        self._window.Render()
        self._grab.Modified()
        self._grab.Update()
        image = self._grab.GetOutput()
        pixels = self._to_numpy(image.GetPointData().GetScalars()).reshape(self.size[1], self.size[0], -1)
        return np.ascontiguousarray(pixels[::-1, :, :3])


def make_renderer(settings: CameraSettings) -> Renderer:
    """The renderer ``settings.renderer`` names; RendererError if it cannot start here."""
    return VtkRenderer(settings) if settings.renderer == "vtk" else RasterRenderer(settings)


def encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    """An RGB image as JPEG (libjpeg-turbo, 4:2:0)."""
    import simplejpeg
    return bytes(simplejpeg.encode_jpeg(image, quality=quality, colorspace="RGB", colorsubsampling="420",
                                        fastdct=True))


def jpeg_size(data: bytes) -> tuple[int, int]:
    """(width, height) [px] of a JPEG from its header; ValueError if it is not one."""
    import simplejpeg
    if len(data) < 4 or data[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG (no start-of-image marker)")
    try:
        height, width, _, _ = simplejpeg.decode_jpeg_header(data)
    except ValueError as exc:
        raise ValueError(f"not a readable JPEG: {exc}") from exc
    return int(width), int(height)
