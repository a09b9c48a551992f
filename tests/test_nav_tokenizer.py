"""WordPiece instruction tokenizer: training, determinism, vocab round trip, padding and truncation."""

import pytest

from bsg.nav.tokenizer import SPECIAL_TOKENS, InstructionTokenizer, build_tokenizer
from m3d2.errors import InputError

TEXTS = [
    "Walk past the kitchen and turn left at the stairs.",
    "Go up the stairs, then wait by the bedroom door.",
    "Turn right and walk into the living room; stop near the sofa.",
    "Exit the bathroom and walk down the hallway to the office.",
] * 3


def test_training_is_deterministic_and_has_special_tokens_first():
    a = InstructionTokenizer.train(TEXTS, vocab_size=200)
    b = InstructionTokenizer.train(list(reversed(TEXTS)), vocab_size=200)
    assert a.vocab() == b.vocab()
    assert tuple(a.vocab()[:5]) == SPECIAL_TOKENS and a.pad_id == 0
    assert a.vocab_size <= 200
    words = [t for t in a.vocab()[5:] if len(t) > 1 and not t.startswith("##")]
    assert words[:3] == ["the", "and", "walk"]  # 27, 9 and 9 times: by frequency, ties alphabetical


def test_encode_pads_truncates_and_marks():
    tok = InstructionTokenizer.train(TEXTS, vocab_size=200)
    ids, mask = tok.encode(["Walk past the kitchen.", "turn"], max_len=6)
    assert ids.shape == mask.shape == (2, 6) and ids.dtype.name == "int64"
    vocab = tok.vocab()
    assert [vocab[i] for i in ids[0]] == ["[CLS]", "walk", "past", "the", "kitchen", "[SEP]"]  # lower-cased
    assert [vocab[i] for i in ids[1][:3]] == ["[CLS]", "turn", "[SEP]"] and mask[1].tolist() == [1, 1, 1, 0, 0, 0]
    long_ids, _ = tok.encode([TEXTS[2]], max_len=5)
    assert long_ids.shape == (1, 5) and vocab[long_ids[0, -1]] == "[SEP]"
    assert tok.decode(ids[0]) == "walk past the kitchen"


def test_lengths_count_untruncated_tokens_and_the_note_names_the_cut_ones():
    tok = InstructionTokenizer.train(TEXTS, vocab_size=200)
    texts = TEXTS[:4]
    n = tok.lengths(texts)
    assert n.tolist() == [len(tok.tokens(t)) for t in texts] and n.min() > 10  # [CLS] ... [SEP], nothing cut
    ids, mask = tok.encode(texts, max_len=8)
    assert mask.sum(1).tolist() == [8, 8, 8, 8]
    assert tok.truncation_note(texts, int(n.max()), "train instructions") is None
    cut = int(n.max()) - 1  # only the longest text(s) lose their end
    note = tok.truncation_note(texts, cut, "train instructions")
    longest = int((n > cut).sum())
    assert note.startswith(f"warning: {longest} of 4 train instructions") and f"max_text_len={cut}" in note
    assert f"longest {int(n.max())}" in note and "--set model.max_text_len=N" in note


def test_save_and_reload_gives_the_same_ids(tmp_path):
    tok = InstructionTokenizer.train(TEXTS, vocab_size=200)
    vocab_file = tok.save(tmp_path / "run")
    assert vocab_file.read_text().splitlines() == tok.vocab()
    again = build_tokenizer(vocab_file)
    text = ["wait by the unknowable xylophone door"]
    assert (again.encode(text)[0] == tok.encode(text)[0]).all()
    assert again.tokens("tacos ☃") == ["[CLS]", "t", "##a", "##c", "##o", "##s", "[UNK]", "[SEP]"]  # spelt, unknown


def test_errors(tmp_path):
    with pytest.raises(InputError, match="no such vocabulary"):
        InstructionTokenizer.from_vocab(tmp_path / "nope.txt")
    (tmp_path / "vocab.txt").write_text("a\nb\n")
    with pytest.raises(InputError, match="special tokens"):
        InstructionTokenizer.from_vocab(tmp_path / "vocab.txt")
    with pytest.raises(InputError, match="no training instructions"):
        build_tokenizer(None, [])
