"""The shipped agent: `agent.pt` (policy-only checkpoint) and how it was made (README.md)."""
