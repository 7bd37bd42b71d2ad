"""Face textures: every face's QR code decodes with an independent decoder (zxing-cpp), layout in metres."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import zxingcpp
from omni_robot_sim.config import SimConfig
from omni_robot_sim.textures import (
    QUIET_ZONE_MODULES,
    REFLECTOR_RGB,
    TEXELS_PER_MODULE,
    face_text,
    pack_atlas,
    render_object_faces,
)
from subgoal_common.payload import PayloadError, parse_payload
from subgoal_common.scenario import load_scenario, scenario_from_mapping


def decode(image: np.ndarray) -> list[str]:
    return [r.text for r in zxingcpp.read_barcodes(np.ascontiguousarray(image))]


def test_zxing_decodes_every_face_texture_of_field3_into_its_payload() -> None:
    scen = load_scenario("field3")
    cfg = SimConfig()
    seen = 0
    for obj in scen.objects:
        for tex in render_object_faces(obj, cfg):
            texts = decode(tex.image)
            assert texts == [tex.text], (obj.id, tex.face)
            p = parse_payload(texts[0])
            assert (p.id, p.face) == (obj.id, tex.face)
            assert p.size == pytest.approx(obj.size)
            assert p.target == pytest.approx(obj.goal, abs=1e-4)
            assert p.holding == pytest.approx(obj.holding, abs=1e-4)
            assert not tex.corrupt
            seen += 1
    assert seen == 12


def test_corrupted_faces_still_decode_but_their_text_is_rejected() -> None:
    data = load_scenario("field3").to_dict()
    data = copy.deepcopy(data)
    data["objects"][1]["corrupt_faces"] = [1, 3]
    scen = scenario_from_mapping(data)
    obj = scen.objects[1]
    for tex in render_object_faces(obj, SimConfig()):
        texts = decode(tex.image)
        assert texts == [tex.text]
        if tex.face in (1, 3):
            assert tex.corrupt
            with pytest.raises(PayloadError):
                parse_payload(texts[0])
        else:
            assert parse_payload(texts[0]).face == tex.face
    good, _ = face_text(obj, 0)
    bad, corrupt = face_text(obj, 1)
    assert corrupt and len(bad) < len(good)


def test_layout_of_a_face_in_metres() -> None:
    cfg = SimConfig()
    obj = load_scenario("field3").objects[0]  # 0.4 x 0.3: faces 0/2 are 0.3 m wide, 1/3 0.4 m
    for tex in render_object_faces(obj, cfg):
        assert tex.width_m == pytest.approx(0.3 if tex.face % 2 == 0 else 0.4)
        assert tex.height_m == pytest.approx(0.25)
        assert tex.qr_modules * TEXELS_PER_MODULE * tex.texel == pytest.approx(0.12)
        img = tex.image
        dark = np.argwhere(img.max(axis=2) < 60)  # QR modules are black
        rows, cols = dark[:, 0], dark[:, 1]
        # symbol extent (finder-pattern outer edges) and position, within one texel
        size_r = (rows.max() - rows.min() + 1) * tex.texel
        size_c = (cols.max() - cols.min() + 1) * tex.texel
        assert size_r == pytest.approx(0.12, abs=1e-9) and size_c == pytest.approx(0.12, abs=1e-9)
        centre_z = tex.height_m - 0.5 * (rows.min() + rows.max() + 1) * tex.texel
        centre_x = 0.5 * (cols.min() + cols.max() + 1) * tex.texel
        assert centre_z == pytest.approx(0.17, abs=tex.texel)
        assert centre_x == pytest.approx(0.5 * tex.width_m, abs=tex.texel)
        # white quiet zone of 4 modules around the symbol
        qz = QUIET_ZONE_MODULES * TEXELS_PER_MODULE
        ring = img[rows.min() - qz : rows.max() + qz + 1, cols.min() - qz : cols.max() + qz + 1].copy()
        ring[qz:-qz, qz:-qz] = 255
        assert (ring == 255).all()
        # the reflector strip: centred, 0.06 m wide, visible below the label down to the floor
        bottom = img[-1]
        strip = np.nonzero((bottom == REFLECTOR_RGB).all(axis=1))[0]
        assert (strip.max() - strip.min() + 1) * tex.texel == pytest.approx(0.06, abs=tex.texel)
        assert 0.5 * (strip.min() + strip.max() + 1) * tex.texel == pytest.approx(0.5 * tex.width_m, abs=tex.texel)


def test_atlas_regions_cover_each_face_exactly() -> None:
    cfg = SimConfig()
    faces = render_object_faces(load_scenario("field3").objects[0], cfg)
    atlas = pack_atlas(faces)
    h, w = atlas.image.shape[:2]
    for tex, (u0, v0, u1, v1) in zip(faces, atlas.regions, strict=False):
        r0, c0 = round(v0 * h), round(u0 * w)
        assert (u1 - u0) * w == pytest.approx(tex.width_m / tex.texel)
        assert (v1 - v0) * h == pytest.approx(tex.height_m / tex.texel)
        crop = atlas.image[r0 : r0 + tex.image.shape[0], c0 : c0 + tex.image.shape[1]]
        assert np.array_equal(crop, tex.image)
