"""Instruction tokenisation: a BERT-style WordPiece tokenizer from the ``tokenizers`` library.

Trained on the training instructions by default (lower-cased, BERT normalisation and pre-tokenisation), or loaded
from a ``vocab.txt`` (e.g. ``bert-base-uncased``'s) for real runs. :meth:`InstructionTokenizer.save` writes the
``vocab.txt`` next to a run's outputs so the run can be reproduced with :meth:`InstructionTokenizer.from_vocab`.

Training builds the vocabulary the way word-level VLN agents do (EnvDrop): the most frequent words of the
instructions, plus every character and its ``##`` continuation so any word can still be spelt. The library's
``WordPieceTrainer`` is not used because its result changes from run to run (hash-map order breaks ties between
equally frequent pairs); this vocabulary is a function of the instructions alone.
"""

from __future__ import annotations

import os
from collections import Counter
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from tokenizers import Tokenizer, decoders, normalizers, pre_tokenizers, processors
from tokenizers.models import WordPiece

from m3d2.errors import InputError
from m3d2.io.atomic import write_text_atomic

PAD, UNK, CLS, SEP, MASK = "[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]"
SPECIAL_TOKENS = (PAD, UNK, CLS, SEP, MASK)


def _assemble(model: WordPiece, lowercase: bool) -> Tokenizer:
    tok = Tokenizer(model)
    tok.normalizer = normalizers.BertNormalizer(
        clean_text=True, handle_chinese_chars=True, strip_accents=None, lowercase=lowercase
    )
    tok.pre_tokenizer = pre_tokenizers.BertPreTokenizer()
    tok.decoder = decoders.WordPiece(prefix="##")
    return tok


class InstructionTokenizer:
    """WordPiece tokenizer adding ``[CLS] ... [SEP]``; ids are those of the vocabulary file order."""

    def __init__(self, tokenizer: Tokenizer):
        vocab = tokenizer.get_vocab()
        missing = [t for t in SPECIAL_TOKENS if t not in vocab]
        if missing:
            raise InputError(f"tokenizer vocabulary lacks the special tokens {', '.join(missing)}")
        tokenizer.add_special_tokens(list(SPECIAL_TOKENS))  # already in the vocabulary: marks them, keeps ids
        tokenizer.post_processor = processors.BertProcessing((SEP, vocab[SEP]), (CLS, vocab[CLS]))
        self._tok = tokenizer
        self.pad_id = vocab[PAD]

    @classmethod
    def train(
        cls, texts: Iterable[str], vocab_size: int = 4000, min_frequency: int = 1, lowercase: bool = True
    ) -> InstructionTokenizer:
        """Build a vocabulary from ``texts``: the special tokens, every character ``c`` and ``##c``, then the words
        seen at least ``min_frequency`` times, most frequent first (ties alphabetical), up to ``vocab_size`` entries
        (exceeded only when the characters alone need more)."""
        probe = _assemble(WordPiece(vocab={t: i for i, t in enumerate(SPECIAL_TOKENS)}, unk_token=UNK), lowercase)
        counts: Counter[str] = Counter()
        for text in texts:
            counts.update(w for w, _ in probe.pre_tokenizer.pre_tokenize_str(probe.normalizer.normalize_str(text)))
        chars = sorted({c for word in counts for c in word})
        words = [
            w for w, n in sorted(counts.items(), key=lambda kv: (-kv[1], kv[0])) if n >= min_frequency and len(w) > 1
        ]
        tokens = list(SPECIAL_TOKENS) + chars + [f"##{c}" for c in chars]
        tokens += words[: max(vocab_size - len(tokens), 0)]
        return cls(_assemble(WordPiece(vocab={t: i for i, t in enumerate(tokens)}, unk_token=UNK), lowercase))

    @classmethod
    def from_vocab(cls, vocab_file: str | os.PathLike, lowercase: bool = True) -> InstructionTokenizer:
        """Load a ``vocab.txt`` (one token per line, id = line number)."""
        path = Path(vocab_file)
        if not path.is_file():
            raise InputError(f"{path}: no such vocabulary file")
        return cls(_assemble(WordPiece.from_file(str(path), unk_token=UNK), lowercase))

    @classmethod
    def from_tokens(cls, tokens: Sequence[str], lowercase: bool = True) -> InstructionTokenizer:
        """The tokenizer of a vocabulary given as its tokens in id order (what a checkpoint stores)."""
        return cls(_assemble(WordPiece(vocab={t: i for i, t in enumerate(tokens)}, unk_token=UNK), lowercase))

    @property
    def vocab_size(self) -> int:
        return self._tok.get_vocab_size()

    def vocab(self) -> list[str]:
        """Tokens in id order."""
        return [t for t, _ in sorted(self._tok.get_vocab().items(), key=lambda kv: kv[1])]

    def save(self, folder: str | os.PathLike) -> Path:
        """Write ``folder/vocab.txt`` (atomic) and return its path."""
        path = Path(folder) / "vocab.txt"
        write_text_atomic(path, "".join(f"{t}\n" for t in self.vocab()))
        return path

    def tokens(self, text: str) -> list[str]:
        return self._tok.encode(text).tokens

    def lengths(self, texts: Sequence[str]) -> np.ndarray:
        """(N,) number of tokens of each text with ``[CLS]`` and ``[SEP]``, untruncated (what :meth:`encode`
        cuts to ``max_len``)."""
        return np.array([len(e.ids) for e in self._tok.encode_batch(list(texts))], dtype=np.int64)

    def truncation_note(self, texts: Sequence[str], max_len: int, what: str) -> str | None:
        """A one-line warning when some of ``texts`` are longer than ``max_len`` tokens (their ends, often the
        goal, are cut off), else None. R4R's joined instructions need about twice R2R's length."""
        n = self.lengths(texts)
        over = int((n > max_len).sum())
        if not over:
            return None
        return (
            f"warning: {over} of {len(n)} {what} ({100 * over / len(n):.1f} %) are longer than "
            f"model.max_text_len={max_len} tokens and lose their ends (longest {int(n.max())}, 99th percentile "
            f"{int(np.percentile(n, 99))}): raise it with --set model.max_text_len=N"
        )

    def encode(self, texts: Sequence[str], max_len: int = 80) -> tuple[np.ndarray, np.ndarray]:
        """(B, L) int64 token ids and (B, L) bool mask, L = min(max_len, longest); ``[CLS] ... [SEP]``, truncated
        to ``max_len`` (keeping the final ``[SEP]``), right-padded with ``[PAD]``."""
        if max_len < 2:
            raise InputError(f"max_len must be >= 2, got {max_len}")
        encs = [self._tok.encode(t).ids for t in texts]
        encs = [e if len(e) <= max_len else e[: max_len - 1] + e[-1:] for e in encs]
        width = max([len(e) for e in encs] + [0])
        ids = np.full((len(encs), width), self.pad_id, dtype=np.int64)
        mask = np.zeros((len(encs), width), dtype=bool)
        for b, e in enumerate(encs):
            ids[b, : len(e)] = e
            mask[b, : len(e)] = True
        return ids, mask

    def decode(self, ids: Sequence[int]) -> str:
        return self._tok.decode(list(ids), skip_special_tokens=True)


def build_tokenizer(
    vocab_file: str | os.PathLike | None, train_texts: Iterable[str] = (), vocab_size: int = 4000
) -> InstructionTokenizer:
    """The run's tokenizer: loaded from ``vocab_file`` when given, else trained on ``train_texts``."""
    if vocab_file:
        return InstructionTokenizer.from_vocab(vocab_file)
    texts = list(train_texts)
    if not texts:
        raise InputError("no vocab.txt given and no training instructions to learn a WordPiece vocabulary from")
    return InstructionTokenizer.train(texts, vocab_size=vocab_size)
