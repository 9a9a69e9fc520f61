"""The walking environments: pure, unbatched ``reset``/``step`` functions over pytree states."""
