"""Tests of the colour classes the stroke planner reasons with (friction_model.color_classes)."""

import numpy as np
import pytest

from friction_model import InputError
from friction_model.color_classes import chromaticity, color_classes


def _regions(colours, n=40, noise=0.01, seed=0):
    """Points of one region per colour (n points each, Gaussian colour noise)."""
    rng = np.random.default_rng(seed)
    rgb = np.concatenate([np.clip(np.asarray(c, float) + rng.normal(0, noise, (n, 3)), 0, 1)
                          for c in colours])
    region = np.repeat(np.arange(len(colours)) * 7 + 3, n)   # labels need not be 0..r-1
    return rgb, region


def test_shading_keeps_one_material_one_class():
    # a red handle lit from 0.64 to 0.85 of full brightness, in steps of one region
    shades = [np.array([0.75, 0.13, 0.17]) * f for f in np.linspace(0.85, 1.15, 8)]
    rgb, region = _regions(shades)
    assert len(np.unique(color_classes(rgb, region))) == 1


def test_different_chromaticity_or_brightness_are_different_classes():
    red, white, grey, black = [0.8, 0.12, 0.16], [0.85, 0.85, 0.83], [0.41, 0.41, 0.43], \
        [0.1, 0.1, 0.1]
    rgb, region = _regions([red, white, grey, black, red, white])
    cls = color_classes(rgb, region)
    assert len(cls) == 6
    assert cls[0] == cls[4]
    assert cls[1] == cls[5]
    assert len({cls[0], cls[1], cls[2], cls[3]}) == 4      # grey and black differ in brightness
    assert cls.tolist()[:4] == [0, 1, 2, 3]                  # numbered by first appearance


def test_an_edge_region_does_not_join_two_classes():
    rng = np.random.default_rng(1)
    red, white = np.array([0.8, 0.12, 0.16]), np.array([0.85, 0.85, 0.83])
    rgb, region = _regions([red, red, white, white])
    # a region straddling the edge: half red, half white points; its mean lies between
    mixed = np.vstack([red + rng.normal(0, 0.01, (20, 3)), white + rng.normal(0, 0.01, (20, 3))])
    rgb = np.vstack([rgb, np.clip(mixed, 0, 1)])
    region = np.concatenate([region, np.full(40, 99)])
    cls = color_classes(rgb, region)
    assert cls[0] == cls[1] != cls[2] == cls[3]
    assert cls[4] in (cls[0], cls[2])                      # joins one side, links nothing


def test_color_classes_errors():
    rgb, region = _regions([[0.5, 0.5, 0.5]])
    with pytest.raises(InputError, match=r"rgb \(n, 3\) and region \(n,\) must match"):
        color_classes(rgb[:, :2], region)
    with pytest.raises(InputError, match=r"rgb \(n, 3\) and region \(n,\) must match"):
        color_classes(rgb, region[:-1])
    with pytest.raises(InputError, match="chroma_tolerance must be a finite number > 0"):
        color_classes(rgb, region, chroma_tolerance=0)
    with pytest.raises(InputError, match="brightness_ratio must be a finite number > 1"):
        color_classes(rgb, region, brightness_ratio=1.0)
    assert color_classes(np.zeros((0, 3)), np.zeros(0, np.int64)).shape == (0,)


def test_two_materials_of_nearly_one_colour_are_two_classes_on_a_clean_camera():
    # the generator's similar pair: each channel within 0.05, chromaticity 0.02 apart,
    # each shaded over a third of its brightness; quantised to 8 bits, no other noise
    a, b = np.array([0.794, 0.712, 0.418]), np.array([0.827, 0.68, 0.385])
    shades = np.linspace(0.8, 1.05, 5)
    rgb, region = _regions([c * s for c in (a, b) for s in shades], noise=0.0)
    rgb = np.round(rgb * 255) / 255
    cls = color_classes(rgb, region)
    assert len(set(cls[:5])) == 1
    assert len(set(cls[5:])) == 1
    assert cls[0] != cls[5]
    # the same pair seen through 0.02 colour noise per channel (chromaticity SD ~0.009
    # inside a region): the tolerance widens to three times that and they are one class
    noisy, region = _regions([c * s for c in (a, b) for s in shades], noise=0.02)
    assert len(np.unique(color_classes(noisy, region))) == 1


def test_chromaticity_is_the_same_in_shade():
    rgb = np.array([[0.8, 0.4, 0.2], [0.4, 0.2, 0.1], [0.0, 0.0, 0.0]])
    c = chromaticity(rgb)
    assert c.shape == (3, 2)
    np.testing.assert_allclose(c[0], [0.8 / 1.4, 0.4 / 1.4])
    np.testing.assert_allclose(c[1], c[0])
    np.testing.assert_array_equal(c[2], [0.0, 0.0])      # black: floored, no division by 0
