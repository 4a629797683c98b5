/*
 * raycast.c: open an octex and ray-cast an image of it, the way a renderer's texture
 * callback uses octex_sample.
 *
 *   raycast OCTEX.otx MODEL OUT.ppm [SIZE] [POINTS.txt VALUES.txt]
 *
 * MODEL is the mesh the octex was made for (a file or builtin:NAME; "-" skips the check).
 * The scene is the unit sphere (the octex of builtin:sphere, say) seen along -z through an
 * orthographic camera covering [-1.1, 1.1]^2, so every pixel's footprint on the surface is
 * the same width and `octex sample --footprint W` can check the values. With POINTS.txt and
 * VALUES.txt it also writes what it looked up and what it got, one point per line.
 *
 * Build: cc -std=c99 raycast.c -Iinclude -Ltarget/release -loctex_c -lm -o raycast
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "octex.h"

/* What a renderer's shading point knows: the reference-pose (undeformed, model-space)
 * position, the shading normal in the same space, and the filter width of the pixel on the
 * surface, in model units. */
typedef struct {
    float ref_position[3];
    float ref_normal[3];
    float filter_width;
} ShadingPoint;

typedef struct {
    const Octex *tex;
    int diffuse; /* the channel, looked up once */
} Texture;

/* The texture callback: one octex_sample per shading point (a renderer that shades in
 * buckets passes the whole bucket in one call instead: consecutive points are faster). */
static int texture_lookup(const Texture *t, const ShadingPoint *sp, float rgb[3]) {
    return octex_sample(t->tex, t->diffuse, 1, sp->ref_position, sp->ref_normal, &sp->filter_width, rgb);
}

static unsigned char to8(float v) {
    if (v <= 0.0f) return 0;
    if (v >= 1.0f) return 255;
    return (unsigned char)(v * 255.0f + 0.5f);
}

int main(int argc, char **argv) {
    if (argc != 4 && argc != 5 && argc != 7) {
        fprintf(stderr, "usage: %s OCTEX.otx MODEL OUT.ppm [SIZE] [POINTS.txt VALUES.txt]\n", argv[0]);
        return 2;
    }
    int size = argc >= 5 ? atoi(argv[4]) : 256;
    if (size < 1 || size > 8192) {
        fprintf(stderr, "error: SIZE must be 1..8192\n");
        return 2;
    }
    int err = 0;
    OctexMesh *mesh = NULL;
    if (argv[2][0] != '-' || argv[2][1] != '\0') {
        mesh = octex_mesh_load(argv[2], &err);
        if (!mesh) {
            fprintf(stderr, "error: %s\n", octex_last_error());
            return 2;
        }
    }
    Octex *tex = octex_open(argv[1], mesh, &err);
    octex_mesh_free(mesh); /* the octex does not need it any more */
    if (!tex) {
        fprintf(stderr, "error: %s (code %d)\n", octex_last_error(), err);
        return 2;
    }
    Texture t = {tex, octex_channel_index(tex, "diffuse")};
    if (t.diffuse < 0 || octex_channel_components(tex, t.diffuse) != 3) {
        fprintf(stderr, "error: %s\n", t.diffuse < 0 ? octex_last_error() : "diffuse is not an RGB channel");
        octex_close(tex);
        return 2;
    }

    FILE *ppm = fopen(argv[3], "wb");
    FILE *pts = argc == 7 ? fopen(argv[5], "w") : NULL;
    FILE *vals = argc == 7 ? fopen(argv[6], "w") : NULL;
    if (!ppm || (argc == 7 && (!pts || !vals))) {
        fprintf(stderr, "error: cannot write the outputs\n");
        octex_close(tex);
        return 2;
    }
    fprintf(ppm, "P6\n%d %d\n255\n", size, size);
    const float extent = 1.1f, pixel = 2.0f * extent / (float)size;
    const float light[3] = {0.4f, 0.5f, 0.77f};
    int status = 0;
    for (int j = 0; j < size && !status; j++) {
        for (int i = 0; i < size; i++) {
            float x = -extent + (i + 0.5f) * pixel, y = extent - (j + 0.5f) * pixel;
            float r2 = x * x + y * y;
            unsigned char px[3] = {12, 12, 12};
            if (r2 < 1.0f) {
                /* The ray (x, y, +inf) -> -z hits the unit sphere at z = sqrt(1 - r^2). */
                ShadingPoint sp = {{x, y, sqrtf(1.0f - r2)}, {x, y, sqrtf(1.0f - r2)}, pixel};
                float rgb[3];
                if (texture_lookup(&t, &sp, rgb) != OCTEX_OK) {
                    fprintf(stderr, "error: %s\n", octex_last_error());
                    status = 2;
                    break;
                }
                float n_dot_l = sp.ref_normal[0] * light[0] + sp.ref_normal[1] * light[1] + sp.ref_normal[2] * light[2];
                float shade = 0.15f + 0.85f * (n_dot_l > 0.0f ? n_dot_l : 0.0f);
                for (int k = 0; k < 3; k++) px[k] = to8(rgb[k] * shade);
                if (pts) {
                    fprintf(pts, "%.9g %.9g %.9g %.9g %.9g %.9g\n", sp.ref_position[0], sp.ref_position[1],
                            sp.ref_position[2], sp.ref_normal[0], sp.ref_normal[1], sp.ref_normal[2]);
                    fprintf(vals, "%.9g %.9g %.9g\n", rgb[0], rgb[1], rgb[2]);
                }
            }
            fwrite(px, 1, 3, ppm);
        }
    }
    fclose(ppm);
    if (pts) fclose(pts);
    if (vals) fclose(vals);
    if (!status) printf("footprint %.9g\n", pixel);
    octex_close(tex);
    return status;
}
