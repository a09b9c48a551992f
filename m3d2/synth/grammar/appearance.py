"""What an object looks like, in words: its colour, material, finish and size, read off its albedo and extents."""

from __future__ import annotations

import numpy as np

from m3d2.synth.catalog import FABRICS, METALS, WHITES, WOODS

COLOURS = {
    "white": (0.92, 0.92, 0.9),
    "cream": (0.9, 0.85, 0.7),
    "beige": (0.8, 0.7, 0.53),
    "light grey": (0.76, 0.78, 0.8),
    "grey": (0.56, 0.56, 0.58),
    "dark grey": (0.3, 0.3, 0.33),
    "black": (0.08, 0.08, 0.1),
    "red": (0.65, 0.15, 0.15),
    "dark red": (0.38, 0.07, 0.07),
    "pink": (0.9, 0.6, 0.65),
    "orange": (0.85, 0.45, 0.15),
    "terracotta": (0.7, 0.35, 0.2),
    "yellow": (0.85, 0.72, 0.28),
    "green": (0.25, 0.52, 0.28),
    "light green": (0.55, 0.78, 0.45),
    "dark green": (0.1, 0.3, 0.14),
    "blue": (0.2, 0.32, 0.62),
    "navy": (0.08, 0.1, 0.32),
    "light blue": (0.56, 0.75, 0.94),
    "purple": (0.45, 0.25, 0.55),
    "brown": (0.55, 0.36, 0.2),
    "light brown": (0.7, 0.52, 0.32),
    "dark brown": (0.33, 0.21, 0.1),
}
COLOUR_WORDS = {
    "grey": ["grey", "gray", "slate grey", "ash grey", "stone grey"],
    "light grey": ["light grey", "light gray", "pale grey", "silver"],
    "dark grey": ["dark grey", "dark gray", "charcoal", "graphite"],
    "white": ["white", "off-white", "snow-white", "bright white", "chalk white"],
    "cream": ["cream", "cream-colored", "ivory", "eggshell"],
    "beige": ["beige", "sand-colored", "khaki", "oatmeal", "buff"],
    "dark red": ["dark red", "maroon", "burgundy", "wine-colored"],
    "navy": ["navy", "navy blue", "dark blue"],
    "light brown": ["light brown", "tan", "honey-colored", "caramel", "camel"],
    "dark brown": ["dark brown", "chocolate brown", "coffee-colored"],
    "brown": ["brown", "chestnut"],
    "yellow": ["yellow", "mustard", "golden", "ochre"],
    "green": ["green", "leafy green", "forest green", "emerald", "olive green"],
    "red": ["red", "crimson", "brick red", "scarlet"],
    "blue": ["blue", "royal blue", "denim blue", "cobalt", "sapphire"],
    "light blue": ["light blue", "sky blue", "pale blue"],
    "orange": ["orange", "rust-colored"],
    "terracotta": ["terracotta", "clay-colored"],
    "black": ["black", "jet black", "ebony", "pitch black"],
}
NO_COLOUR = {"window", "mirror", "stairs", "staircase", "railing"}  # their colour is of glass or frame, not the thing
FRAMED = {"picture"}  # their colour is their frame's
ABSOLUTE_SIZES = {  # kind: (axis, from, to, word); axis 0 is the width, 2 the height
    "bed": [(0, 1.3, 1.5, "double"), (0, 1.5, 1.7, "queen-size"), (0, 1.7, 9, "king-size")],
    "cabinet": [(2, 1.5, 9, "tall"), (2, 0, 1.1, "low")],
    "kitchen cabinet": [(2, 1.5, 9, "tall"), (2, 0, 1.1, "low")],
    "bookshelf": [(2, 1.7, 9, "tall"), (2, 0, 1.45, "short")],
    "dining table": [(0, 1.6, 9, "long")],
    "sofa": [(0, 2.2, 9, "long"), (0, 0, 1.95, "two-seater")],
    "plant": [(2, 1.45, 9, "tall")],
    "picture": [(0, 0.85, 9, "large"), (0, 0, 0.55, "small")],
    "window": [(0, 1.3, 9, "wide"), (0, 0, 1.0, "narrow")],
    "tv": [(0, 1.15, 9, "big"), (0, 0, 0.9, "small")],
    "curtain": [(2, 2.15, 9, "long")],
}
MATERIALS = {"wood": WOODS, "metal": METALS, "fabric": FABRICS, "white": WHITES}
MATERIAL_WORDS = {
    "wood": ["wooden", "wood"],
    "metal": ["metal", "metallic", "steel"],
    "fabric": ["fabric", "cloth"],
    "ceramic": ["ceramic", "porcelain"],
}
FINISHES = {  # what each palette entry of the catalog looks like, by material and entry
    ("wood", 0): ["oak", "medium-toned wood"],
    ("wood", 1): ["pine", "maple", "light wood"],
    ("wood", 2): ["walnut", "dark wood", "mahogany", "espresso"],
    ("wood", 3): ["birch", "pale wood", "blond wood"],
    ("metal", 0): ["dark metal", "gunmetal", "black metal"],
    ("metal", 1): ["chrome", "stainless steel", "brushed metal"],
}
UPHOLSTERED = {"chair", "office chair", "sofa", "stool", "bed"}
MADE_OF = {  # the materials a kind's largest part is built from in the catalog (white ones: ceramic)
    **dict.fromkeys(["chair", "bed"], {"wood", "fabric"}),
    "office chair": {"metal", "fabric"},
    **dict.fromkeys(
        [
            "dining table",
            "coffee table",
            "desk",
            "cabinet",
            "kitchen cabinet",
            "dresser",
            "door",
            "bookshelf",
            "kitchen counter",
            "stool",
            "box",
        ],
        {"wood"},
    ),
    **dict.fromkeys(["sofa", "pillow", "curtain", "rug"], {"fabric"}),
    "picture": {"wood", "metal"},
    **dict.fromkeys(["refrigerator", "stove", "kitchen sink", "washing machine"], {"metal"}),
    **dict.fromkeys(["toilet", "sink"], {"white"}),
}
MATERIAL_NEAR, MATERIAL_MARGIN = 0.15, 0.06  # palette jitter is at most 0.08 a channel (0.14 in RGB distance)


def colour_name(rgb) -> str:
    """The nearest of :data:`COLOURS` to an RGB albedo in [0, 1]."""
    names = list(COLOURS)
    d = np.linalg.norm(np.array([COLOURS[n] for n in names]) - np.asarray(rgb)[None], axis=1)
    return names[int(np.argmin(d))]


def material_name(rgb, name: str) -> str | None:
    """'wood', 'metal', 'fabric' or 'ceramic' where the albedo is near one palette of the catalog and clearly
    nearer to it than to any other; None where the colour does not tell."""
    d = {m: float(np.min(np.linalg.norm(np.array(p) - np.asarray(rgb)[None], axis=1))) for m, p in MATERIALS.items()}
    best = min(d, key=d.get)
    if d[best] > MATERIAL_NEAR or any(d[m] < d[best] + MATERIAL_MARGIN for m in d if m != best):
        return None
    if best not in MADE_OF.get(name, ()):
        return None
    return "ceramic" if best == "white" else best


def size_word(name: str, size) -> str | None:
    """An adjective that an object's own extents (dx wide, dy deep, dz high, metres) make true, e.g. a 'king-size'
    bed, a 'tall' bookshelf; None for the middling ones."""
    for axis, lo, hi, word in ABSOLUTE_SIZES.get(name, []):
        if lo <= size[axis] < hi:
            return word
    return None


def finish_of(rgb, material: str) -> tuple[str, int] | None:
    """(material, index of the nearest entry of its catalog palette), e.g. ('wood', 2) for dark wood."""
    palette = MATERIALS.get(material)
    if palette is None:
        return None
    return material, int(np.argmin(np.linalg.norm(np.array(palette) - np.asarray(rgb)[None], axis=1)))
