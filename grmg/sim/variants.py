"""Scene variants A-D, CALVIN's four environments in miniature.

Each variant moves the drawer cabinet, the sliding door and the button/lamp, shifts the region
where blocks start, and changes the table's look and the lighting. A, B and C are for training;
D is held out for evaluation. Everything a variant changes is data here, so the scene builder,
the tasks and the expert all read the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

TRAIN_VARIANTS = ("A", "B", "C")
HELD_OUT_VARIANT = "D"


@dataclass(frozen=True)
class Variant:
    name: str
    # table appearance: builtin texture kind ("flat", "checker", "gradient") and two colours
    table_texture: str
    table_rgb1: tuple[float, float, float]
    table_rgb2: tuple[float, float, float]
    # directional key light: position and diffuse colour
    light_pos: tuple[float, float, float]
    light_rgb: tuple[float, float, float]
    # cabinet: x of the drawer's front face when closed, y of its centre
    drawer_xy: tuple[float, float]
    # sliding door: x of the panel, y of its centre position (door slides +-DOOR_TRAVEL around it)
    door_xy: tuple[float, float]
    # push button and the lamp it switches
    button_xy: tuple[float, float]
    lamp_xy: tuple[float, float]
    # blocks start inside this box: ((x_min, x_max), (y_min, y_max))
    block_region: tuple[tuple[float, float], tuple[float, float]]


VARIANTS: dict[str, Variant] = {
    "A": Variant(
        name="A",
        table_texture="flat",
        table_rgb1=(0.62, 0.46, 0.30),
        table_rgb2=(0.50, 0.36, 0.22),
        light_pos=(0.6, 0.6, 1.6),
        light_rgb=(0.75, 0.75, 0.75),
        drawer_xy=(0.50, -0.32),
        door_xy=(0.69, 0.03),
        button_xy=(0.44, 0.31),
        lamp_xy=(0.60, 0.33),
        block_region=((0.40, 0.52), (-0.10, 0.10)),
    ),
    "B": Variant(
        name="B",
        table_texture="checker",
        table_rgb1=(0.55, 0.55, 0.58),
        table_rgb2=(0.42, 0.42, 0.45),
        light_pos=(0.2, -0.8, 1.5),
        light_rgb=(0.85, 0.85, 0.80),
        drawer_xy=(0.50, 0.32),
        door_xy=(0.69, -0.04),
        button_xy=(0.45, -0.31),
        lamp_xy=(0.61, -0.34),
        block_region=((0.42, 0.54), (-0.12, 0.08)),
    ),
    "C": Variant(
        name="C",
        table_texture="gradient",
        table_rgb1=(0.35, 0.45, 0.60),
        table_rgb2=(0.20, 0.28, 0.40),
        light_pos=(1.0, 0.0, 1.4),
        light_rgb=(0.90, 0.80, 0.65),
        drawer_xy=(0.50, -0.31),
        door_xy=(0.69, 0.00),
        button_xy=(0.43, 0.30),
        lamp_xy=(0.62, 0.30),
        block_region=((0.39, 0.51), (-0.08, 0.12)),
    ),
    "D": Variant(
        name="D",
        table_texture="checker",
        table_rgb1=(0.30, 0.48, 0.32),
        table_rgb2=(0.22, 0.36, 0.24),
        light_pos=(-0.2, 0.5, 1.3),
        light_rgb=(0.65, 0.70, 0.80),
        drawer_xy=(0.49, 0.31),
        door_xy=(0.69, -0.03),
        button_xy=(0.46, -0.32),
        lamp_xy=(0.60, -0.31),
        block_region=((0.41, 0.53), (-0.11, 0.11)),
    ),
}


def get_variant(name: str) -> Variant:
    try:
        return VARIANTS[name.upper()]
    except KeyError:
        raise ValueError(f"unknown scene variant {name!r}; choose one of {', '.join(VARIANTS)}") from None
