"""How a solve ended (`Status`): IPOPT's return status or one of the search's own outcomes."""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """A solve's outcome. IPOPT's members carry the names of its ApplicationReturnStatus as CasADi reports them
    (`stats()["return_status"]`), so a status reads and writes as the same text in the solution files."""

    SOLVE_SUCCEEDED = "Solve_Succeeded"
    ACCEPTABLE = "Solved_To_Acceptable_Level"
    INFEASIBLE = "Infeasible_Problem_Detected"
    SEARCH_DIRECTION_TOO_SMALL = "Search_Direction_Becomes_Too_Small"
    DIVERGING = "Diverging_Iterates"
    USER_STOP = "User_Requested_Stop"
    FEASIBLE_POINT = "Feasible_Point_Found"
    MAX_ITERATIONS = "Maximum_Iterations_Exceeded"
    RESTORATION_FAILED = "Restoration_Failed"
    STEP_COMPUTATION_ERROR = "Error_In_Step_Computation"
    MAX_CPU_TIME = "Maximum_CpuTime_Exceeded"
    MAX_WALL_TIME = "Maximum_WallTime_Exceeded"
    TOO_FEW_DEGREES_OF_FREEDOM = "Not_Enough_Degrees_Of_Freedom"
    INVALID_PROBLEM = "Invalid_Problem_Definition"
    INVALID_OPTION = "Invalid_Option"
    INVALID_NUMBER = "Invalid_Number_Detected"
    UNRECOVERABLE_EXCEPTION = "Unrecoverable_Exception"
    NON_IPOPT_EXCEPTION = "NonIpopt_Exception_Thrown"
    INSUFFICIENT_MEMORY = "Insufficient_Memory"
    INTERNAL_ERROR = "Internal_Error"
    NOT_RUN = "not run"  # no IPOPT call returned (the start raised before its first stage finished)
    NON_FINITE = "non-finite iterate"  # IPOPT returned NaN or inf
    NOT_POLISHED = "not polished (coarse grid only)"  # a coarse optimum: never reported as an optimum
    UNKNOWN = "unknown"  # a status text IPOPT added after this list was written

    @property
    def converged(self) -> bool:
        """Whether IPOPT reports a (locally) optimal point: to its tolerance or to its acceptable level."""
        return self in (Status.SOLVE_SUCCEEDED, Status.ACCEPTABLE)

    @classmethod
    def of(cls, text: object) -> Status:
        """The member named by a status text; UNKNOWN for a text that no member carries (a newer IPOPT's)."""
        try:
            return cls(str(text))
        except ValueError:
            return cls.UNKNOWN
