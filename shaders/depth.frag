#version 330 core
// Depth only: the fixed-function depth is the output.

void main() {
}
