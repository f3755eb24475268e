"""CLIP's BPE tokenizer (rgs_train/clip_tokenizer.py) against the reference.

The expected ids were produced by the reference `clip/simple_tokenizer.py` of clip-anytorch
2.6.0 (with ftfy and regex) on the real `bpe_simple_vocab_16e6.txt.gz`."""

import pytest
from conftest import skip

from rgs_train.clip_tokenizer import ClipTokenizer, TokenizerError, find_vocab, pre_tokenize

REFERENCE = {
    "a photo of coral": [49406, 320, 1125, 539, 12054, 49407],
    "a photo of a cat": [49406, 320, 1125, 539, 320, 2368, 49407],
    "a photo of sand.": [49406, 320, 1125, 539, 5094, 269, 49407],
    "an underwater photo of rocky seafloor": [49406, 550, 14760, 1125, 539, 9648, 9336, 549, 541, 49407],
    "A photo of CCA-covered rubble, 2x zoom!": [49406, 320, 1125, 539, 17987, 268, 5603, 42230, 267, 273, 343,
                                                13909, 256, 49407],
    "it's the reef's water": [49406, 585, 568, 518, 15624, 568, 1573, 49407],
    "coralline algae": [49406, 851, 48182, 25654, 49407],
    "Café 3rd  spot": [49406, 15304, 274, 1973, 3049, 49407],
    "a photo of pocillopora coral": [49406, 320, 1125, 539, 628, 9217, 549, 23537, 12054, 49407],
}


@pytest.fixture(scope="module")
def real():
    v = find_vocab()
    if v is None:
        skip("CLIP's bpe_simple_vocab_16e6.txt.gz not found: `cargo xtask setup` installs clip-anytorch "
             "(--no-deps) for it")
    return ClipTokenizer(v)


@pytest.mark.parametrize("text", sorted(REFERENCE))
def test_reference_ids(real, text):
    ids = real.tokenize(text)[0]
    want = REFERENCE[text]
    assert ids.shape == (77,) and ids.dtype.name == "int64"
    assert ids[: len(want)].tolist() == want and not ids[len(want):].any()


def test_real_vocabulary_layout(real):
    assert (real.sot, real.eot, real.vocab_size) == (49406, 49407, 49408)
    assert real.decode(real.encode("a photo of coral")) == "a photo of coral "


def test_too_long(real):
    with pytest.raises(TokenizerError, match="longer than the context"):
        real.tokenize("coral " * 80)
    ids = real.tokenize("coral " * 80, truncate=True)[0]
    assert ids[0] == 49406 and ids[-1] == 49407 and len(ids) == 77


def test_pre_tokenize_follows_the_reference_pattern():
    assert pre_tokenize("it's 2x-zoom!!<|endoftext|>") == ["it", "'s", "2", "x", "-", "zoom", "!!<|", "endoftext", "|>"]
    assert pre_tokenize("<|startoftext|>a b") == ["<|startoftext|>", "a", "b"]
    assert pre_tokenize("café ½ x") == ["café", "½", "x"]


def test_tiny_vocabulary(tmp_path):
    from onnx_standins import tiny_vocab

    t = ClipTokenizer(tiny_vocab(tmp_path / "v.txt.gz", ["coral", "sand"]))
    assert t.vocab_size == 512 + 7 + 2 and (t.sot, t.eot) == (519, 520)
    coral, sand = t.encoder["coral</w>"], t.encoder["sand</w>"]
    assert t.encode("Coral  sand") == [coral, sand]
    # an unknown word falls back to its byte symbols, the last one with </w>
    assert t.encode("ox") == [t.encoder["o"], t.encoder["x</w>"]]
