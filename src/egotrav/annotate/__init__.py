"""Automatic annotation: footsteps, prompts, masks and refined labels."""
