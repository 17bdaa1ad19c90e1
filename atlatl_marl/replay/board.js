// The board of an Atlatl game in an <svg>, drawn from the data of
// atlatl_marl.replay.viewer.board_data (layout, style, units) and one frame at a time (see
// frame() there). Shared by the replay viewer and the live play page; it draws what
// render.rgb_array draws, from the same layout and style. With options.page the status band
// above the board is left out (the page prints that line itself) and the board scales with the
// window (the page's CSS sizes it from --aspect); key() draws the key beside it.
function AtlatlBoard(board, D, options) {
  "use strict";
  const S = D.style;
  const R = S.radius;
  const NS = board.namespaceURI;
  const page = !!(options && options.page);

  function rgb(c) { return "rgb(" + c[0] + "," + c[1] + "," + c[2] + ")"; }
  function el(tag, attrs, parent) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    (parent || board).appendChild(e);
    return e;
  }
  function points(c, offsets) {
    return offsets.map(function (o) { return (c[0] + o[0]) + "," + (c[1] + o[1]); }).join(" ");
  }

  // Static layer: background, terrain, the city rings (recoloured per frame).
  if (page) {
    // the hexes' own extent: no status band above, no padding to the picture's minimum width
    const right = Math.max.apply(null, D.centres.map(function (c) { return c[0]; })) + R + S.margin;
    const w = Math.min(D.size[0], Math.ceil(right)), h = D.size[1] - S.header;
    board.setAttribute("viewBox", "0 " + S.header + " " + w + " " + h);
    document.documentElement.style.setProperty("--aspect", String(w / h));  // the page sizes the board by it
    board.setAttribute("data-natural-width", w);
  } else {
    board.setAttribute("width", D.size[0]);
    board.setAttribute("height", D.size[1]);
    board.setAttribute("viewBox", "0 0 " + D.size[0] + " " + D.size[1]);
  }
  el("rect", {x: 0, y: 0, width: D.size[0], height: D.size[1], fill: rgb(S.background)});
  const scene = el("g", {});
  D.centres.forEach(function (c, h) {
    const t = el("polygon", {points: points(c, D.corners), fill: rgb(S.terrain[D.terrain[h]]),
                             stroke: rgb(S.hex_edge), "stroke-width": 1}, scene);
    el("title", {}, t).textContent = D.hex_names[h] + " " + D.terrain_names[D.terrain[h]];
  });
  const rings = D.cities.map(function (h) {
    return el("polygon", {points: points(D.centres[h], D.ring), fill: "none",
                          "stroke-width": S.city_ring_width, "stroke-linejoin": "round"}, scene);
  });
  const statusText = page ? null : el("text", {x: S.margin, y: S.header / 2, "font-size": S.status_font,
                                              "font-family": S.font_family, "dominant-baseline": "central",
                                              fill: rgb(S.text), style: "white-space: pre"}, scene);
  const layer = el("g", {}, scene);
  const marks = el("g", {}, scene);  // drawn over the units: what the page lets one click

  function drawUnit(u, hex, label, onMove) {
    const unit = D.units[u];
    const g = el("g", {"data-unit": u}, layer);
    el("title", {}, g).textContent = unit.name;
    AtlatlBoard.drawUnit(D, D.centres[hex], unit.faction, unit.type, label, onMove, g);
  }

  function drawLine(line) {
    const a = D.centres[line.from_hex], b = D.centres[line.to_hex];
    if (line.kind === "fire") {
      el("line", {x1: a[0], y1: a[1], x2: b[0], y2: b[1], stroke: rgb(S.fire),
                  "stroke-width": S.fire_width, class: "fire"}, layer);
      el("circle", {cx: b[0], cy: b[1], r: S.fire_ring * R, fill: "none", stroke: rgb(S.fire),
                    "stroke-width": S.fire_width}, layer);
    } else {
      el("line", {x1: a[0], y1: a[1], x2: b[0], y2: b[1], stroke: rgb(S.move),
                  "stroke-width": S.move_width, class: "move"}, layer);
      el("circle", {cx: a[0], cy: a[1], r: S.move_dot * R, fill: rgb(S.move)}, layer);
    }
  }

  function clear(g) { while (g.firstChild) g.removeChild(g.firstChild); }

  return {
    // Draw one frame: units, city owners, the last decision's line, the status line.
    show: function (f) {
      clear(layer);
      clear(marks);
      rings.forEach(function (ring, k) {
        const owner = f.city_owner[k];
        ring.setAttribute("stroke", rgb(owner === D.neutral ? S.owner_neutral : S.faction[owner]));
      });
      f.unit_hex.forEach(function (hex, u) { if (hex >= 0) drawUnit(u, hex, f.unit_label[u], u === f.unit_on_move); });
      if (f.line) drawLine(f.line);
      if (statusText) statusText.textContent = f.status_text;
    },
    // The board's key, into the list element `list` (AtlatlBoard.key).
    key: function (list, targets) { AtlatlBoard.key(list, D, targets, NS); },
    // A clickable hex over the board (a legal target), coloured by kind ("move" or "fire").
    mark: function (hex, kind, attrs) {
      const colour = kind === "fire" ? S.target_fire : S.target_move;
      return el("polygon", Object.assign({points: points(D.centres[hex], D.ring), fill: rgb(colour),
                                          "fill-opacity": 0.35, stroke: rgb(colour), "stroke-width": 2},
                                         attrs || {}), marks);
    },
  };
}

// One unit as rgb_array draws it: the faction's box with the type symbol, the outline marking
// the unit on move, the strength below; centred on the hex centre c, in the SVG group g.
AtlatlBoard.drawUnit = function (D, c, faction, type, label, onMove, g) {
  "use strict";
  const S = D.style, R = S.radius, NS = g.namespaceURI;
  function rgb(x) { return "rgb(" + x[0] + "," + x[1] + "," + x[2] + ")"; }
  function el(tag, attrs) {
    const e = document.createElementNS(NS, tag);
    for (const k in attrs) e.setAttribute(k, attrs[k]);
    g.appendChild(e);
    return e;
  }
  const bw = S.box_half_w * R, bh = S.box_half_h * R, by = c[1] + S.box_dy * R;
  const l = c[0] - bw, t = by - bh, r = c[0] + bw, b = by + bh;
  // Pillow draws an outline inside the box; SVG centres the stroke on the edge.
  const w = onMove ? S.on_move_width : 1, inset = (w - 1) / 2;
  el("rect", {x: l + inset, y: t + inset, width: 2 * bw - 2 * inset, height: 2 * bh - 2 * inset,
              fill: rgb(S.faction[faction]), stroke: rgb(onMove ? S.on_move : S.unit_edge), "stroke-width": w});
  const sym = {stroke: rgb(S.symbol), "stroke-width": S.symbol_width, fill: "none"};
  if (type === D.types.infantry || type === D.types.mechinf) {
    el("line", Object.assign({x1: l, y1: t, x2: r, y2: b}, sym));
    el("line", Object.assign({x1: l, y1: b, x2: r, y2: t}, sym));
  }
  if (type === D.types.armor || type === D.types.mechinf) {
    el("ellipse", Object.assign({cx: c[0], cy: by, rx: S.ellipse_rx * bw, ry: S.ellipse_ry * bh}, sym));
  }
  if (type === D.types.artillery) {
    el("circle", {cx: c[0], cy: by, r: S.dot * R, fill: rgb(S.symbol)});
  }
  if (label !== null) {
    const text = el("text", {x: c[0], y: c[1] + S.label_dy * R, "font-size": S.label_font,
                             "font-family": S.font_family, "text-anchor": "middle",
                             "dominant-baseline": "central", fill: rgb(S.text)});
    text.textContent = label;
  }
};

// The key of the board, as items of the list element `list`: a small drawing and what it means,
// for the sides, the unit types on this board, the unit on move, the cities' holders, the last
// decision's fire and move lines, with `targets` the clickable marks (the play page), and the
// terrain on this board.
AtlatlBoard.key = function (list, D, targets, SVG) {
  "use strict";
  const S = D.style, R = S.radius;
  const dy = Math.sqrt(3) * R / 2;
  function rgb(x) { return "rgb(" + x[0] + "," + x[1] + "," + x[2] + ")"; }
  function points(c, offsets) {
    return offsets.map(function (o) { return (c[0] + o[0]) + "," + (c[1] + o[1]); }).join(" ");
  }
  function item(text, draw, kind) {
    const li = document.createElement("li");
    li.setAttribute("data-key", kind);
    const svg = document.createElementNS(SVG, "svg");
    svg.setAttribute("viewBox", (-R - 2) + " " + (-dy - 2) + " " + (2 * R + 4) + " " + (2 * dy + 4));
    svg.setAttribute("aria-hidden", "true");
    const g = document.createElementNS(SVG, "g");
    svg.appendChild(g);
    function el(tag, attrs) {
      const e = document.createElementNS(SVG, tag);
      for (const k in attrs) e.setAttribute(k, attrs[k]);
      g.appendChild(e);
      return e;
    }
    draw(el, g);
    const span = document.createElement("span");
    span.textContent = text;
    li.appendChild(svg);
    li.appendChild(span);
    list.appendChild(li);
  }
  const clear = S.terrain[D.terrain_names.indexOf("clear")];
  function hex(el, fill) {
    el("polygon", {points: points([0, 0], D.corners), fill: rgb(fill || clear), stroke: rgb(S.hex_edge),
                   "stroke-width": 1});
  }
  // the unit types on this board, in the rules' order
  const names = {infantry: "infantry", mechinf: "mechanised infantry", armor: "armour", artillery: "artillery"};
  const types = Object.keys(names).filter(function (t) {
    return D.units.some(function (u) { return u.type === D.types[t]; });
  });
  const first = types.length ? D.types[types[0]] : D.types.infantry;
  [0, 1].forEach(function (f) {
    item((f === 0 ? "blue" : "red") + " unit, its strength below", function (el, g) {
      hex(el); AtlatlBoard.drawUnit(D, [0, 0], f, first, "100", false, g);
    }, "side");
  });
  types.forEach(function (t) {
    item(names[t], function (el, g) { hex(el); AtlatlBoard.drawUnit(D, [0, 0], 0, D.types[t], null, false, g); }, "type");
  });
  item("the unit on move (outlined)", function (el, g) {
    hex(el); AtlatlBoard.drawUnit(D, [0, 0], 0, first, null, true, g);
  }, "on-move");
  [[0, "city held by blue"], [1, "city held by red"], [D.neutral, "city held by nobody"]].forEach(function (c) {
    item(c[1], function (el) {
      hex(el, S.terrain[D.terrain_names.indexOf("urban")]);
      el("polygon", {points: points([0, 0], D.ring), fill: "none", "stroke-width": S.city_ring_width,
                     "stroke-linejoin": "round", stroke: rgb(c[0] === D.neutral ? S.owner_neutral : S.faction[c[0]])});
    }, "city");
  });
  item("the last decision: fire (ring on the target)", function (el) {
    el("line", {x1: -R, y1: 0, x2: R * 0.5, y2: 0, stroke: rgb(S.fire), "stroke-width": S.fire_width});
    el("circle", {cx: R * 0.5, cy: 0, r: S.fire_ring * R, fill: "none", stroke: rgb(S.fire),
                  "stroke-width": S.fire_width});
  }, "fire");
  item("the last decision: move (dot where it came from)", function (el) {
    el("line", {x1: -R * 0.5, y1: 0, x2: R, y2: 0, stroke: rgb(S.move), "stroke-width": S.move_width});
    el("circle", {cx: -R * 0.5, cy: 0, r: S.move_dot * R, fill: rgb(S.move)});
  }, "move");
  if (targets) {
    [["target_move", "click: move there"], ["target_fire", "click: fire at that enemy"]].forEach(function (m) {
      item(m[1], function (el) {
        hex(el);
        const c = S[m[0]];
        el("polygon", {points: points([0, 0], D.ring), fill: rgb(c), "fill-opacity": 0.35, stroke: rgb(c),
                       "stroke-width": 2});
      }, m[0]);
    });
  }
  const present = [];
  D.terrain.forEach(function (t) { if (present.indexOf(t) < 0) present.push(t); });
  present.sort(function (a, b) { return a - b; }).forEach(function (t) {
    item(D.terrain_names[t], function (el) { hex(el, S.terrain[t]); }, "terrain");
  });
};
