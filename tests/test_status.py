"""A solve's outcome as a type: IPOPT's texts read as members; only its two optimal outcomes count as converged."""

from mjhop.solution import Status


def test_only_ipopts_optimal_outcomes_are_converged():
    assert {s for s in Status if s.converged} == {Status.SOLVE_SUCCEEDED, Status.ACCEPTABLE}


def test_a_status_text_reads_as_its_member_and_an_unknown_one_as_unknown():
    assert Status.of("Maximum_CpuTime_Exceeded") is Status.MAX_CPU_TIME
    assert Status.of("Some_New_Ipopt_Status") is Status.UNKNOWN
    assert not Status.UNKNOWN.converged
    assert f"{Status.MAX_ITERATIONS}" == "Maximum_Iterations_Exceeded"  # the files' text
