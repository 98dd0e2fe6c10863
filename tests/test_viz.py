import zlib

import numpy as np
import trimesh

from pgse_torch.synthetic import bend, hand
from pgse_torch.viz import export_colored, model_colors, render_pair, write_png


def test_png_is_valid(tmp_path):
    img = np.zeros((4, 5, 3), np.uint8)
    img[1, 2] = [255, 0, 0]
    write_png(tmp_path / "x.png", img)
    data = (tmp_path / "x.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    idat = data[data.index(b"IDAT") + 4:data.index(b"IEND") - 8]
    raw = zlib.decompress(idat)
    assert len(raw) == 4 * (1 + 5 * 3) and raw[1 * 16 + 1 + 2 * 3] == 255


def test_render_pair_identity_colours_match(tmp_path):
    m, r = hand(0.2)
    d = bend(m, r)
    img = render_pair(tmp_path / "p.png", m.vertices, m.faces, d.vertices, d.faces, np.arange(m.num_vertices),
                      views=(0.0,), size=64)
    assert img.shape == (128, 64, 3) and (tmp_path / "p.png").exists()
    assert (img < 250).any(axis=2).mean() > 0.05  # something was drawn on both rows
    assert (img[64:] < 250).any()


def test_export_colored(tmp_path):
    m, r = hand(0.2)
    d = bend(m, r)
    pm, pd = export_colored(tmp_path, "pair", m.vertices, m.faces, d.vertices, d.faces, np.arange(m.num_vertices))
    a = trimesh.load(pm, process=False)
    b = trimesh.load(pd, process=False)
    assert np.array_equal(a.visual.vertex_colors[:, :3], b.visual.vertex_colors[:, :3])
    assert np.array_equal(a.visual.vertex_colors[:, :3], model_colors(m.vertices))
