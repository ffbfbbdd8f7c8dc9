"""The baseline: a bare FastAPI endpoint that parses the same body as POST .../trials and answers a constant.

No auth, no database, no teacher: what one uvicorn worker costs per request
before teachd does anything. Run: ``uvicorn benchmarks.bare_app:app``.
"""

from fastapi import FastAPI

from server.api.schemas.trials import TrialBatch

app = FastAPI()
_ANSWER = {"accepted": 1, "duplicates": 0, "counted": 1, "decisions": [],
           "assignment": {"level": 1, "decision": "stay", "previous_level": 1, "estimate": {}, "seq": 0,
                          "graduated": False, "trial_count": 0}}


@app.post("/v1/students/{student_id}/trials")
async def post_trials(student_id: str, body: TrialBatch) -> dict:
    return _ANSWER
