/* Side-by-side figure for tidemark's detector: the AprilTag 3 C library
 * (Debian libapriltag-dev) with its default settings on one thread, over a
 * PGM frame tidemark rendered (benches/detect.rs --pgm). Prints each tag
 * found as `id x0 y0 ... x3 y3` on stdout and the median time of 30 runs
 * after 3 of warm-up on stderr. Given several frames, it detects once in
 * each and prints `FRAME ms` before each frame's tags (for
 * benches/opencv/compare.py --apriltag).
 * Build: cc apriltag_bench.c -o apriltag_bench -lapriltag -lm */
#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <time.h>

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Reads the PGM tidemark writes ("P5\nW H\n255\n" then the bytes). */
static uint8_t *read_pgm(const char *path, int *w, int *h) {
    FILE *f = fopen(path, "rb");
    int max = 0;
    if (!f || fscanf(f, "P5 %d %d %d", w, h, &max) != 3 || max != 255 || fgetc(f) == EOF) {
        fprintf(stderr, "%s: not a readable PGM\n", path);
        exit(2);
    }
    uint8_t *buf = malloc((size_t)*w * *h);
    if (fread(buf, 1, (size_t)*w * *h, f) != (size_t)*w * *h) {
        fprintf(stderr, "%s: truncated\n", path);
        exit(2);
    }
    fclose(f);
    return buf;
}

static double ms_between(struct timespec a, struct timespec b) {
    return (b.tv_sec - a.tv_sec) * 1e3 + (b.tv_nsec - a.tv_nsec) / 1e6;
}

static void print_tags(zarray_t *d) {
    for (int i = 0; i < zarray_size(d); i++) {
        apriltag_detection_t *det;
        zarray_get(d, i, &det);
        printf("%d %.4f %.4f %.4f %.4f %.4f %.4f %.4f %.4f\n", det->id, det->p[0][0],
               det->p[0][1], det->p[1][0], det->p[1][1], det->p[2][0], det->p[2][1],
               det->p[3][0], det->p[3][1]);
    }
}

int main(int argc, char **argv) {
    if (argc < 2) {
        fprintf(stderr, "usage: %s FRAME.pgm [FRAME.pgm ...]\n", argv[0]);
        return 2;
    }
    apriltag_family_t *tf = tag36h11_create();
    apriltag_detector_t *td = apriltag_detector_create();
    apriltag_detector_add_family(td, tf);
    td->nthreads = 1; /* quad_decimate, sigma, refine_edges: the defaults */
    if (argc > 2) {
        for (int k = 1; k < argc; k++) {
            int w = 0, h = 0;
            uint8_t *buf = read_pgm(argv[k], &w, &h);
            image_u8_t im = {.width = w, .height = h, .stride = w, .buf = buf};
            struct timespec a, b;
            clock_gettime(CLOCK_MONOTONIC, &a);
            zarray_t *d = apriltag_detector_detect(td, &im);
            clock_gettime(CLOCK_MONOTONIC, &b);
            printf("%s %.3f\n", argv[k], ms_between(a, b));
            print_tags(d);
            apriltag_detections_destroy(d);
            free(buf);
        }
        apriltag_detector_destroy(td);
        tag36h11_destroy(tf);
        return 0;
    }
    int w = 0, h = 0;
    uint8_t *buf = read_pgm(argv[1], &w, &h);
    image_u8_t frame = {.width = w, .height = h, .stride = w, .buf = buf};
    image_u8_t *im = &frame;
    double times[33];
    int found = 0;
    for (int n = 0; n < 33; n++) {
        struct timespec a, b;
        clock_gettime(CLOCK_MONOTONIC, &a);
        zarray_t *d = apriltag_detector_detect(td, im);
        clock_gettime(CLOCK_MONOTONIC, &b);
        times[n] = ms_between(a, b);
        found = zarray_size(d);
        if (n == 32) {
            print_tags(d);
        }
        apriltag_detections_destroy(d);
    }
    qsort(times + 3, 30, sizeof(double), cmp);
    fprintf(stderr, "apriltag 3 C library, tag36h11, defaults, 1 thread: %d found, median %.2f ms (p10 %.2f, p90 %.2f)\n",
           found, times[3 + 15], times[3 + 3], times[3 + 27]);
    apriltag_detector_destroy(td);
    tag36h11_destroy(tf);
    free(buf);
    return 0;
}
