"""ccil_rl.labels.neighbours: exact, chunked nearest-neighbour search with an excluded row per point."""
import pytest
import torch

from ccil_rl.labels.neighbours import nearest_rows


def test_chunks_agree_with_a_brute_force_search_and_the_excluded_row_is_skipped():
    generator = torch.Generator().manual_seed(0)
    reference = torch.randn(50, 3, generator=generator)
    points = reference[:20] + 1e-4 * torch.randn(20, 3, generator=generator)  # each next to its own row
    brute = ((points[:, None] - reference[None]) ** 2).sum(-1).sqrt()
    distances, indices = nearest_rows(points, reference, chunk=7)
    assert torch.equal(indices, torch.arange(20))
    assert torch.allclose(distances, brute.min(1).values)
    own = torch.arange(20)
    brute[own, own] = float("inf")
    distances, indices = nearest_rows(points, reference, exclude=own, chunk=7)
    assert torch.equal(indices, brute.argmin(1)) and not torch.any(indices == own)
    assert torch.allclose(distances, brute.min(1).values)


def test_gaps_far_below_the_matmul_resolution_are_measured():
    reference = torch.full((4, 39), 10.0)
    reference[1:, 0] += torch.tensor([1.0, 2.0, 3.0])
    points = reference[:1] + 1e-3
    distances, _ = nearest_rows(points, reference)
    assert distances.item() == pytest.approx(1e-3 * 39 ** 0.5, rel=1e-2)


def test_an_exclusion_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="exclude has 2 rows for 3 points"):
        nearest_rows(torch.zeros(3, 2), torch.zeros(5, 2), exclude=torch.tensor([0, 1]))
