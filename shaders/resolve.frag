#version 330 core
// Sample 0 of a multisampled attachment, copied as it is: a resolve that never averages, so a
// normal or an object ID stays that of one surface (the one covering the pixel's sample 0).
#ifdef RESOLVE_INTEGER
uniform isampler2DMS u_source;
out ivec4 f_value;
#else
uniform sampler2DMS u_source;
out vec4 f_value;
#endif

void main() {
    f_value = texelFetch(u_source, ivec2(gl_FragCoord.xy), 0);
}
