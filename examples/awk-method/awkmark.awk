# The awk part of awkmark (see awkmark). Reads OFF files: "OFF", "nv nf ne", nv vertex lines, nf faces.
function next_chip() {  # Park-Miller minimal standard generator: exact in double arithmetic
    state = (state * 16807) % 2147483647
    return state < 1073741824 ? -1 : 1
}
function fail(msg) { print "awkmark: " msg > "/dev/stderr"; failed = 1; exit 3 }
FNR == 1 { file++; line = 0; nv[file] = -1 }
/^[ \t]*(#|$)/ { next }
{
    line++
    if (line == 1) { if ($1 != "OFF") fail(FILENAME ": not an OFF file"); next }
    if (line == 2) { nv[file] = $1 + 0; nf[file] = $2 + 0; next }
    i = line - 3
    if (i < nv[file]) { X[file, i] = $1 + 0; Y[file, i] = $2 + 0; Z[file, i] = $3 + 0; next }
    if (file == 1) face[i - nv[1]] = $0
}
END {
    if (failed) exit 3
    n = nv[1]
    if (n <= 0) fail("no vertices")
    cx = cy = cz = 0
    for (i = 0; i < n; i++) { cx += X[1, i]; cy += Y[1, i]; cz += Z[1, i] }
    cx /= n; cy /= n; cz /= n
    R = 0
    for (i = 0; i < n; i++) {
        dx = X[1, i] - cx; dy = Y[1, i] - cy; dz = Z[1, i] - cz
        r[i] = sqrt(dx * dx + dy * dy + dz * dz); R += r[i]
        if (r[i] > 0) { ux[i] = dx / r[i]; uy[i] = dy / r[i]; uz[i] = dz / r[i] } else { ux[i] = uy[i] = uz[i] = 0 }
    }
    R /= n
    state = key % 2147483646 + 1
    if (mode == "embed") {
        m = length(bits)
        if (bits !~ /^[01]*$/) fail("BITS must be a 0/1 string")
        printf "OFF\n%d %d 0\n", n, nf[1] > out
        for (i = 0; i < n; i++) {
            s = next_chip()
            if (m > 0) s *= 2 * substr(bits, i % m + 1, 1) - 1
            a = alpha * R * s
            printf "%.17g %.17g %.17g\n", X[1, i] + a * ux[i], Y[1, i] + a * uy[i], Z[1, i] + a * uz[i] > out
        }
        for (j = 0; j < nf[1]; j++) print face[j] > out
        exit 0
    }
    if (nv[2] != n) fail("the tested mesh has " nv[2] " vertices, the original " n ": awkmark needs the same vertex ids")
    nb = nbits + 0
    for (j = 0; j < nb; j++) vote[j] = 0
    sxy = sxx = syy = 0
    for (i = 0; i < n; i++) {
        c = next_chip()
        d = (X[2, i] - X[1, i]) * ux[i] + (Y[2, i] - Y[1, i]) * uy[i] + (Z[2, i] - Z[1, i]) * uz[i]
        if (nb > 0) vote[i % nb] += c * d
        else { sg = d > 0 ? 1 : (d < 0 ? -1 : 0); sxy += c * sg; sxx += 1; syy += sg * sg }
    }
    if (nb > 0) {
        out_bits = ""
        for (j = 0; j < nb; j++) out_bits = out_bits (vote[j] > 0 ? "1" : "0")
        printf "{\"bits\": \"%s\"}\n", out_bits
    } else {
        rho = (syy > 0) ? sxy / sqrt(sxx * syy) : 0
        printf "{\"rho\": %.17g, \"n_watermarked\": %d}\n", rho, n
    }
}
