"""patchdata/dataset/integrity.py split by concept: checksums and the manifest's seal, the
MCAP record parser, the Parquet checks, and the verification with its report; every name the
tree imports from integrity still comes from there."""

from __future__ import annotations

import pytest

from patchdata.dataset import checksums, integrity, mcap_records, parquet_checks

HOMES = {
    checksums: [
        "BLOCK_SIZE",
        "MANIFEST_CHECKSUM_KEY",
        "MANIFEST_CHECKSUMS_KEY",
        "FileDigest",
        "hash_file",
        "read_hashed",
        "recorded_digests",
        "seal_manifest",
        "manifest_seal",
    ],
    mcap_records: ["MCAP_MAGIC", "McapContents", "check_mcap", "check_mcap_ends"],
    parquet_checks: ["check_parquet", "parquet_rows"],
    integrity: [
        "EPISODE",
        "TABLE",
        "LEROBOT",
        "MANIFEST",
        "Finding",
        "Verification",
        "derived_files",
        "digest_derived",
        "file_kind",
        "repair_command",
        "verify_session",
        "check_episode_files",
        "table_rows",
        "unexpected_in_table",
    ],
}


@pytest.mark.parametrize("module", list(HOMES), ids=lambda m: m.__name__)
def test_each_name_lives_in_its_concept_and_integrity_still_exports_it(module):
    for name in HOMES[module]:
        assert getattr(integrity, name) is getattr(module, name), name
        assert name in integrity.__all__, name
        obj = getattr(module, name)
        if hasattr(obj, "__module__") and callable(obj):
            assert obj.__module__ == module.__name__, name


def test_integrity_error_is_one_class():
    from patchdata.dataset.errors import IntegrityError

    assert integrity.IntegrityError is mcap_records.IntegrityError is parquet_checks.IntegrityError is IntegrityError
