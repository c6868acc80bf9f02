"""What a person sees: figures and videos, drawn from saved traces; nothing is simulated."""
