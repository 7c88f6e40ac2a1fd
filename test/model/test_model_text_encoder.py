"""The offline hashing text encoder: deterministic ids, padding, a spec a checkpoint can compare."""

import zlib

import torch

from pa_bicoop_ros.model.text_encoder import TextEncoderConfig
from pa_bicoop_ros.model.text_encoder import PADDING_ID, START_ID, build_text_encoder

CONFIG = TextEncoderConfig(name="hashing", vocabulary_size=1000, max_tokens=5, layers=1)


def test_tokenizer_is_case_and_punctuation_insensitive_and_pads_and_truncates():
    encoder = build_text_encoder(CONFIG, width=16, heads=2, mlp_ratio=2)
    ids, padding = encoder.tokenize(["Lift the BALL!", "lift the ball", "", "a b c d e f g"])
    assert torch.equal(ids[0], ids[1])
    assert ids[0, 0] == START_ID and ids[0, 4] == PADDING_ID
    assert ids[2].tolist() == [START_ID, 0, 0, 0, 0] and padding[2].tolist() == [False, True, True, True, True]
    assert not padding[3].any()  # 7 words truncated to max_tokens - 1 = 4
    assert bool(((ids >= 2) | (ids <= 1)).all()) and int(ids.max()) < CONFIG.vocabulary_size
    # The id rule itself, pinned: a silent change would scramble every trained checkpoint.
    assert int(ids[0, 3]) == 2 + zlib.crc32(b"ball") % 998


def test_padding_does_not_change_the_real_tokens():
    torch.manual_seed(0)
    encoder = build_text_encoder(CONFIG, width=16, heads=2, mlp_ratio=2).eval()
    ids, padding = encoder.tokenize(["push box"])
    changed = ids.clone()
    changed[0, 3:] = 7  # garbage where the mask says padding
    with torch.no_grad():
        assert torch.allclose(encoder(ids, padding)[0, :3], encoder(changed, padding)[0, :3], atol=1e-6)


def test_spec_names_the_tokenizer_rule():
    spec = build_text_encoder(CONFIG, 16, 2, 2).spec()
    assert spec == {
        "name": "hashing",
        "vocabulary_size": 1000,
        "max_tokens": 5,
        "tokenizer": "lowercase-alnum-words-crc32/v1",
    }
