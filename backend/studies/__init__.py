"""The blind Turing test: statistics (`stats`), clip building (`clips`), the study and vote
logic without HTTP (`crud`), rate limits (`limits`) and the voting benchmark (`bench`)."""
