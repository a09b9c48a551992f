"""Words for objects, rooms, storeys, counts and REVERIE's verbs, and the little morphology they need."""

from __future__ import annotations

# Words for things. Every surface form of a kind is its own, except the head noun ("chair" also names office
# chairs), which :meth:`Referrer.matches` accounts for.
OBJECT_WORDS = {
    "chair": ["chair"],
    "office chair": ["office chair", "desk chair", "swivel chair"],
    "dining table": ["dining table"],
    "coffee table": ["coffee table"],
    "desk": ["desk", "writing desk", "work desk"],
    "sofa": ["sofa", "couch", "settee"],
    "bed": ["bed"],
    "cabinet": ["cabinet", "storage cabinet"],
    "kitchen cabinet": ["kitchen cabinet", "cupboard", "kitchen cupboard"],
    "dresser": ["dresser", "chest of drawers", "bureau"],
    "pillow": ["pillow", "cushion", "throw pillow"],
    "picture": ["picture", "painting", "framed picture", "artwork", "framed print", "wall art"],
    "door": ["door"],
    "plant": ["plant", "houseplant", "indoor plant"],
    "potted plant": ["potted plant", "flower pot", "plant pot"],
    "sink": ["sink", "basin", "washbasin", "wash basin"],
    "kitchen sink": ["kitchen sink"],
    "toilet": ["toilet", "toilet bowl", "commode"],
    "tv": ["TV", "television", "TV set", "flat screen", "flat-screen TV"],
    "computer monitor": ["computer monitor", "computer screen", "display"],
    "floor lamp": ["floor lamp", "standing lamp", "floor light"],
    "table lamp": ["table lamp"],
    "bookshelf": ["bookshelf", "bookcase", "shelving unit", "book shelf", "set of shelves"],
    "refrigerator": ["refrigerator", "fridge"],
    "stove": ["stove", "oven", "cooker", "range", "stovetop"],
    "kitchen counter": ["kitchen counter", "countertop", "worktop"],
    "curtain": ["curtain", "drape", "curtain panel"],
    "stool": ["stool"],
    "mirror": ["mirror", "wall mirror", "looking glass"],
    "washing machine": ["washing machine", "washer", "laundry machine"],
    "stairs": ["staircase", "stairs", "stairway"],
    "staircase": ["staircase", "stairs", "stairway"],
    "railing": ["railing", "banister", "handrail"],
    "box": ["box", "storage box", "crate"],
    "rug": ["rug", "carpet", "area rug", "mat"],
    "ceiling lamp": [
        "ceiling lamp",
        "ceiling light",
        "pendant light",
        "hanging lamp",
        "light fixture",
        "overhead light",
    ],
}
HANGING = {"picture", "mirror"}
RELATIONS = ("<closest>", "<furthest>", "<lies_between>", "<on_top>")  # what 'there is a ...' cannot say
LONG = {"sofa", "kitchen counter", "bed", "bookshelf", "dining table", "desk", "kitchen cabinet"}  # walked along
OVERHEAD = {"rug": "<over>", "ceiling lamp": "<under>"}  # walked over or under, when right on the path
PLURAL_FREE = {"stairs"}
ROOM_WORDS = {
    "living room": ["living room", "lounge", "sitting room"],
    "bedroom": ["bedroom"],
    "kitchen": ["kitchen", "kitchen area", "cooking area"],
    "bathroom": ["bathroom", "restroom", "washroom", "powder room", "lavatory"],
    "dining room": ["dining room", "dining area", "eating area"],
    "office": ["office", "study", "home office", "workroom"],
    "hallway": ["hallway", "hall", "corridor", "passageway", "passage", "walkway"],
    "laundry room": ["laundry room", "laundry", "utility room"],
    "entryway": ["entryway", "entrance hall", "foyer"],
    "family room": ["family room", "den"],
    "game room": ["game room", "games room", "playroom"],
    "closet": ["closet", "walk-in closet"],
    "porch": ["porch"],
    "garage": ["garage"],
    "stairs": ["stair hall", "stairwell", "landing"],  # not 'staircase': walking 'down' it would read as descending
}
HALL_LIKE = {"hallway", "entryway", "porch"}
FLOORS = {
    0: ["the ground floor", "the main floor", "the lower level"],
    1: ["the second floor", "the upper floor", "the upper level"],
    2: ["the third floor", "the third level"],
}
ORDINALS = ["first", "second", "third", "fourth", "fifth"]
NUMBERS = "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen fifteen".split()

EXTRA_VERBS = {
    "chair": [
        "push in",
        "pull out",
        "dust off",
        "carry over",
        "sit on",
        "straighten up",
        "vacuum under",
        "reposition",
        "tuck in",
        "polish",
        "fetch",
    ],
    "door": [
        "shut",
        "lock",
        "unlock",
        "hold open",
        "knock on",
        "wipe down",
        "paint",
        "prop open",
    ],
    "table": ["clear", "set", "polish", "tidy up", "dust", "clear off", "sanitize", "wipe off", "lay the cloth on"],
    "picture": ["take down", "adjust", "look at", "photograph", "level", "rehang", "tilt", "examine", "admire"],
    "cabinet": ["close", "empty", "organize", "look inside", "wipe down", "lock", "restock", "sort through", "shut"],
    "cushion": ["straighten", "pick up", "bring me", "wash", "plump up", "fetch", "put away", "rearrange", "shake out"],
    "window": ["close", "shut", "wash", "unlatch", "wipe", "polish", "check", "lock", "draw the blinds on"],
    "sofa": ["tidy up", "brush off", "sit on", "straighten", "fluff the cushions on", "sanitize", "dust off"],
    "bed": ["change the sheets on", "straighten", "strip", "smooth out", "put fresh linen on", "fluff the pillows on"],
    "chest_of_drawers": ["empty", "polish", "look in", "organize", "close", "wipe down", "sort through"],
    "plant": ["prune", "trim", "move", "mist", "check on", "repot", "feed", "fertilize", "turn"],
    "sink": ["rinse", "wipe", "unclog", "dry", "disinfect", "polish", "drain", "empty"],
    "toilet": ["scrub", "disinfect", "wipe down", "check", "sanitize", "unclog", "bleach"],
    "tv_monitor": ["switch off", "switch on", "wipe", "unplug", "mute", "adjust", "reset"],
    "lighting": ["switch on", "switch off", "check", "replace the bulb in", "dim", "unplug", "fix"],
    "shelving": ["organize", "wipe down", "arrange the books on", "clean", "sort", "straighten the books on"],
    "appliances": ["switch off", "wipe down", "empty", "inspect", "unplug", "check on", "turn on", "defrost", "open"],
}
GENERIC_VERBS = ["find", "check", "look at", "inspect"]
PARTICLES = {"off", "down", "up", "out", "over", "open", "in", "on", "away", "back"}
INSEPARABLE = {"look", "sit", "knock", "check"}


def verb_it(verb: str) -> str:
    """The verb phrase with 'it' as its object: 'dust it off', 'bring it to me', 'look at it'."""
    if verb.endswith(" me"):
        return f"{verb[:-3]} it to me"
    head, _, particle = verb.rpartition(" ")
    if particle in PARTICLES and head and head not in INSEPARABLE and " " not in head:
        return f"{head} it {particle}"
    return f"{verb} it"


def words_for(name: str, table: dict[str, list[str]]) -> list[str]:
    return table.get(name, [name])


def head_noun(name: str) -> str:
    return name.split()[-1]


def plural(word: str) -> str:
    if word in PLURAL_FREE:
        return word
    if word.endswith("shelf"):
        return word[:-1] + "ves"
    return word + ("es" if word.endswith(("sh", "ch", "x", "ss")) else "s")


def indefinite(phrase: str) -> str:
    """'the red chair' -> 'a red chair' (an before a vowel letter)."""
    rest = phrase[4:] if phrase.startswith("the ") else phrase
    return ("an " if rest[:1].lower() in "aeiou" else "a ") + rest
