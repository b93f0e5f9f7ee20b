"""The Playback workspace: synthesized speech played in sync, recording, the live microphone, export."""
