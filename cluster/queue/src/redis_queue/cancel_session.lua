-- Drops every queued job of a session that has closed.
-- ARGV: prefix, session. Returns how many.
local P, s = ARGV[1], ARGV[2]
local q = P .. 'q:' .. s
local objects = redis.call('ZRANGE', q, 0, -1)
for _, o in ipairs(objects) do
  redis.call('HDEL', P .. 'job', s .. ':' .. o)
  redis.call('HDEL', P .. 'jobgen', s .. ':' .. o)
  redis.call('HDEL', P .. 'attempts', s .. ':' .. o)
end
redis.call('DEL', q)
redis.call('SREM', P .. 'live', s)
redis.call('SREM', P .. 'ringset', s)
redis.call('LREM', P .. 'ring', 0, s)
if #objects > 0 then redis.call('HINCRBY', P .. 'stats', 'cancelled', #objects) end
return #objects
