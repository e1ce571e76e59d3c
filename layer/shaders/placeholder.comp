#version 460
// What the driver gets for a shader module the pass could not lower: a
// valid module, so that the handle exists, and that no pipeline is ever
// made from (the layer refuses those pipelines first).
layout(local_size_x = 1) in;
void main() {}
