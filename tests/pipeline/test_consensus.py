"""The Recognition Coherence Matrix, worked by hand (paper §2.4, equations 1 and 2)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.consensus import alpha, coherence_matrix, consensus, resolve
from pipeline.recognition import Match


def _m(source: str, box: tuple[int, int, int, int], rho: float, kind: str = "socket") -> Match:
    return Match(kind, source, box, ((box[0] + box[2]) / 2, (box[1] + box[3]) / 2), rho)


def test_alpha_equation_1() -> None:
    assert alpha((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0
    # offset by 5 px along x: union 150 px, enclosing box 15 × 10 = 150 px
    assert alpha((0, 0, 10, 10), (5, 0, 15, 10)) == pytest.approx(1.0)
    # offset diagonally by 5 px: union 175, enclosing 225
    assert alpha((0, 0, 10, 10), (5, 5, 15, 15)) == pytest.approx(175 / 225)
    assert alpha((0, 0, 10, 10), (20, 0, 30, 10)) == 0.0


def test_matrix_by_hand() -> None:
    colour = [_m("colour", (0, 0, 10, 10), 0.8), _m("colour", (50, 0, 60, 10), 0.7)]
    depth = [_m("depth", (5, 5, 15, 15), 0.9)]
    matrix = coherence_matrix(colour, depth)
    expected = np.array([[175 / 225, 0.5], [0.0, 0.5], [0.5, -np.inf]])
    np.testing.assert_allclose(matrix, expected)


def test_greedy_selection_by_hand() -> None:
    colour = [_m("colour", (0, 0, 10, 10), 0.8), _m("colour", (50, 0, 60, 10), 0.7)]
    depth = [_m("depth", (5, 5, 15, 15), 0.9), _m("depth", (100, 0, 110, 10), 0.6)]
    # R = [[0.78, 0, 0.5], [0, 0, 0.5], [0.5, 0.5, -inf]]: first (c0, d0), then c1 alone, then d1 alone
    instances = resolve(colour, depth)
    assert [(i.rho_colour, i.rho_depth) for i in instances] == [(0.8, 0.9), (0.7, None), (None, 0.6)]
    assert [i.alpha for i in instances] == pytest.approx([175 / 225, 0.5, 0.5])
    both = instances[0]
    # equation (2): c = (ρ_D c_D + ρ_C c_C) / (ρ_D + ρ_C), with c_C = (5, 5), c_D = (10, 10)
    assert both.centre == pytest.approx(((0.9 * 10 + 0.8 * 5) / 1.7, (0.9 * 10 + 0.8 * 5) / 1.7))
    assert both.source == "both" and instances[1].source == "colour" and instances[2].source == "depth"


def test_one_candidate_pairs_with_one_other_only() -> None:
    colour = [_m("colour", (0, 0, 10, 10), 0.8)]
    depth = [_m("depth", (0, 0, 10, 10), 0.9), _m("depth", (2, 0, 12, 10), 0.95)]
    instances = resolve(colour, depth)
    assert len(instances) == 2
    assert instances[0].alpha == 1.0 and instances[0].rho_depth == 0.9
    assert instances[1].rho_colour is None


def test_one_physical_object_gets_one_type() -> None:
    matches = [_m("depth", (0, 0, 17, 17), 0.97, "switch_1gang"), _m("colour", (0, 0, 17, 17), 0.8, "switch_1gang"),
               _m("depth", (0, 0, 17, 17), 0.70, "socket_1gang"), _m("colour", (40, 0, 57, 17), 0.6, "sign")]
    kept = consensus(matches, overlap=0.3)
    assert sorted(i.type for i in kept) == ["sign", "switch_1gang"]


def test_alpha_of_boxes_that_are_not_squares_at_the_origin() -> None:
    # intersection 6 × 12 = 72, union 200 + 168 − 72 = 296, enclosing box (2, 10)–(20, 30) = 360
    assert alpha((2, 10, 12, 30), (6, 14, 20, 26)) == pytest.approx(296 / 360)
    assert alpha((6, 14, 20, 26), (2, 10, 12, 30)) == pytest.approx(296 / 360)


def test_a_fused_instance_weighs_each_axis_and_spans_both_boxes() -> None:
    colour = Match("socket", "colour", (10, 40, 30, 50), (20.0, 45.0), 0.6)
    depth = Match("socket", "depth", (14, 36, 34, 48), (24.0, 42.0), 0.9)
    lone = Match("socket", "depth", (200, 100, 220, 110), (210.0, 105.0), 0.7)
    fused, alone = resolve([colour], [depth, lone])
    assert fused.centre == pytest.approx(((0.9 * 24 + 0.6 * 20) / 1.5, (0.9 * 42 + 0.6 * 45) / 1.5))
    assert fused.box == (10, 36, 34, 50)
    assert alone.centre == (210.0, 105.0) and alone.box == lone.box and alone.rho_depth == 0.7


def test_several_lone_matches_of_one_source_each_become_an_instance() -> None:
    far = [(0, 0, 10, 10), (50, 0, 60, 10), (100, 0, 110, 10)]
    assert len(resolve([], [_m("depth", box, 0.8) for box in far])) == 3
    assert len(resolve([_m("colour", box, 0.8) for box in far], [])) == 3


def test_matches_pair_only_with_their_own_type() -> None:
    """A socket seen in colour where depth saw a switch is two candidates, not one fused socket or switch."""
    colour_socket = _m("colour", (0, 0, 17, 17), 0.8, "socket_1gang")
    depth_switch = _m("depth", (0, 0, 17, 17), 0.9, "switch_1gang")
    kept = consensus([colour_socket, depth_switch], overlap=0.3)
    assert [(i.type, i.source) for i in kept] == [("switch_1gang", "depth")]


def test_overlap_at_the_threshold_keeps_both() -> None:
    """Overlap is shared pixels over the smaller box: 3 × 10 of 10 × 10 is exactly 0.3."""
    matches = [_m("depth", (0, 0, 10, 10), 0.9, "socket_1gang"), _m("depth", (7, 0, 17, 10), 0.8, "switch_1gang")]
    assert len(consensus(matches, overlap=0.3)) == 2
    assert len(consensus(matches, overlap=0.29)) == 1
